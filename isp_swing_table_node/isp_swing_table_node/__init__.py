"""isp_swing_table_node package."""
