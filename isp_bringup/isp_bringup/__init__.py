"""isp_bringup package."""
