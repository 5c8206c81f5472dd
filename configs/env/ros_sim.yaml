# the node against the simulator behind ROS (`python -m safelang.ros_sim config=NAME` in another shell):
# env=ros plus the simulator's segmentation (detector=semantic) and its ground truth (abides, IoU)
defaults: [ros, _self_]
topics: {segmentation: /semantic/image, map: /map}
ground_truth: true
