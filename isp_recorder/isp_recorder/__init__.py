"""Record the ISP graph into rosbag2 MCAP bags (isp_record) and replay them (isp_play)."""
