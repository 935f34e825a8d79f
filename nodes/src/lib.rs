//! `wncs_nodes`: the ROS 2 node suite over DDS.
//!
//! Empty until the node-suite issue (DESIGN.md sections 3-4); nodes will call the
//! `wncs` library for every equation.
