# a recording replayed open-loop: poses from the file, the planner's and the filter's actions logged, not applied.
# env.path: a TUM folder (`python -m safelang.record`), a ROS 1 .bag or a ROS 2 bag folder (sqlite3 | MCAP).
# A bag is read on the topics of env=ros (env.topics.NAME=/topic, pose_source, frames, base_from_camera).
defaults: [ros, _self_]
name: sequence
path: ???                    # env.path=DIR|FILE.bag
topics: {segmentation: /semantic/image, map: /map}    # used when the bag has them
