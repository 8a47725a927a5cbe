# The thesis's capture (chapter 5, Fig. 5.3): A.R.T. DTrack2, 12 ARTtrack2/3 cameras at 60 Hz, body
# targets on the volunteer plus two targets each on the wheelchair chassis and on its wheels.
# Fig. 5.3 lists 18 targets (two waist targets: one-piece and multi-part) where the text says 17.
# The thesis gives no DTrack ids: the order below (id = index, from 0 as DTrack numbers 6d bodies)
# is this package's convention; edit it to match the DTrack2 body calibration of your room.
# Use: ros2 run mocap_bridge mocap_node --ros-args --params-file <this file>
/**:
  ros__parameters:
    body_names:
      - glasses          # 0  AGT4
      - shoulder_left    # 1  UT
      - shoulder_right   # 2  UT
      - dorsal           # 3  DT
      - upper_arm_left   # 4  HBT
      - upper_arm_right  # 5  HBT
      - forearm_left     # 6  UBT
      - forearm_right    # 7  UBT
      - hand_left        # 8  HT
      - hand_right       # 9  HT
      - waist            # 10 WT, one-piece
      - waist_multipart  # 11 WT, multi-part
      - upper_leg_left   # 12 FBT
      - upper_leg_right  # 13 FBT
      - lower_leg_left   # 14 TBT
      - lower_leg_right  # 15 TBT
      - foot_left        # 16 FT
      - foot_right       # 17 FT
      - chair            # 18 chassis target 1
      - chair_rear       # 19 chassis target 2
      - wheel_left       # 20 wheel target
      - wheel_right      # 21 wheel target
    vehicle_body: chair
    vehicle_child_frame: chair
    frame_id: mocap
    port: 5000
