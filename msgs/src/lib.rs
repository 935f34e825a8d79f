//! `wncs_msgs`: the Rust side of the ROS 2 interface package of the same name.
//!
//! Empty until the node-suite issue adds `msg/*.msg` and their generated types
//! (DESIGN.md section 5).
