name: plan_slam
