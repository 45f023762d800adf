"""isp_plant_node package."""
