name: safe_slam
