"""What every layer stands on: the errors (errors), JSON output (output), the ROS environment (rosenv)."""
