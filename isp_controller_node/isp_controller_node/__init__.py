"""isp_controller_node package."""
