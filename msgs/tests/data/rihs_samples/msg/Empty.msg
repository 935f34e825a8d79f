# No fields: rosidl gives it the member structure_needs_at_least_one_member (uint8).
