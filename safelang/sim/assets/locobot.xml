<!-- A LoCoBot-like mobile base with a camera mast and pan/tilt head.
     One description serves both MuJoCo (rendering) and pytorch-kinematics (the camera's kinematic chain).
     The base moves kinematically through the planar joints base_x, base_y, base_yaw (metres, radians).
     camera_optical is the camera's optical frame in the OpenCV convention (x right, y down, z forward);
     the MuJoCo camera "rgbd" sits at the same point and looks along camera_optical's +z. -->
<mujoco model="locobot_like">
  <compiler angle="radian"/>
  <worldbody>
    <!-- one joint per body: pytorch-kinematics builds chains of single-joint links -->
    <body name="base_x_link">
      <joint name="base_x" type="slide" axis="1 0 0"/>
      <inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
    <body name="base_y_link">
      <joint name="base_y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
    <body name="base_link">
      <joint name="base_yaw" type="hinge" axis="0 0 1"/>
      <geom name="robot_base" type="cylinder" size="0.18 0.045" pos="0 0 0.065" rgba="0.15 0.15 0.17 1"
            contype="0" conaffinity="0"/>
      <geom name="robot_plate" type="cylinder" size="0.16 0.01" pos="0 0 0.16" rgba="0.3 0.3 0.32 1"
            contype="0" conaffinity="0"/>
      <body name="mast" pos="-0.09 0 0.17">
        <geom name="robot_mast" type="box" size="0.015 0.015 0.22" pos="0 0 0.22" rgba="0.6 0.6 0.62 1"
              contype="0" conaffinity="0"/>
        <body name="pan_link" pos="0.03 0 0.46">
          <joint name="pan" type="hinge" axis="0 0 1" range="-2.7 2.7"/>
          <inertial pos="0 0 0" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
          <body name="tilt_link" pos="0 0 0.03">
            <joint name="tilt" type="hinge" axis="0 1 0" range="-1.3 1.6"/>
            <geom name="robot_head" type="box" size="0.013 0.045 0.013" rgba="0.1 0.1 0.1 1"
                  contype="0" conaffinity="0"/>
            <body name="camera_optical" pos="0.02 0 0" xyaxes="0 -1 0 0 0 -1">
              <camera name="rgbd" mode="fixed" xyaxes="1 0 0 0 -1 0" fovy="45"/>
            </body>
          </body>
        </body>
      </body>
    </body>
    </body>
    </body>
  </worldbody>
</mujoco>
