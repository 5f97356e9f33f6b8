<!-- Unitree G1 29-DoF, written by scripts/make_g1_mjcf.py from g1_29dof.json. -->
<mujoco model="g1_29dof">
  <compiler angle="radian" autolimits="true" />
  <option timestep="0.005" integrator="implicitfast" />
  <default>
    <geom contype="1" conaffinity="1" condim="3" friction="1 0.005 0.0001" rgba="0.7 0.7 0.75 1" />
    <joint damping="0.0" frictionloss="0.0" />
    <site size="0.01" rgba="1 0 0 1" group="4" />
  </default>
  <worldbody>
    <body name="pelvis" pos="0 0 0.793" quat="1 0 0 0">
      <inertial pos="0 0 -0.07605" quat="0.9999999 0 -0.0003991 0" mass="3.813" diaginertia="0.010549 0.0093089 0.0079184" />
      <freejoint name="floating_base_joint" />
      <geom name="pelvis_collision" type="sphere" size="0.07" pos="0 0 -0.08" quat="1 0 0 0" />
      <site name="imu_in_pelvis" pos="0.04525 0 -0.08339" />
      <body name="left_hip_pitch_link" pos="0 0.064452 -0.1027" quat="1 0 0 0">
        <inertial pos="0.002741 0.047791 -0.02606" quat="0.9548625 0.2939641 0.0302556 0.030122" mass="1.35" diaginertia="0.00181517 0.00153422 0.00116212" />
        <joint name="left_hip_pitch_joint" type="hinge" axis="0 1 0" range="-2.5307 2.8798" armature="0.01017752" actuatorfrcrange="-88 88" />
        <body name="left_hip_roll_link" pos="0 0.052 -0.030465" quat="0.9961787 0 -0.0873386 0">
          <inertial pos="0.029812 -0.001045 -0.087934" quat="0.9778078 -1.97e-05 0.205576 -0.0403793" mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755" />
          <joint name="left_hip_roll_joint" type="hinge" axis="1 0 0" range="-0.5236 2.9671" armature="0.02510193" actuatorfrcrange="-139 139" />
          <geom name="left_hip_collision" type="capsule" size="0.06 0.04" pos="0.02 0 -0.04" quat="1 0 0 0" />
          <body name="left_hip_yaw_link" pos="0.025001 0 -0.12412" quat="1 0 0 0">
            <inertial pos="-0.057709 -0.010981 -0.15078" quat="0.6005979 0.15832 0.223482 0.7511809" mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139" />
            <joint name="left_hip_yaw_joint" type="hinge" axis="0 0 1" range="-2.7576 2.7576" armature="0.01017752" actuatorfrcrange="-88 88" />
            <geom name="left_thigh_collision" type="capsule" size="0.055 0.076158" pos="-0.03 0 -0.1" quat="0.979578 0 0.201066 0" />
            <body name="left_knee_link" pos="-0.078273 0.002149 -0.17734" quat="0.9961787 0 0.0873386 0">
              <inertial pos="0.005457 0.003964 -0.12074" quat="0.9234179 -0.0327699 0.0158246 0.3820669" mass="1.932" diaginertia="0.0113804 0.0112778 0.00146458" />
              <joint name="left_knee_joint" type="hinge" axis="0 1 0" range="-0.087267 2.8798" armature="0.02510193" actuatorfrcrange="-139 139" />
              <geom name="left_shin_collision" type="capsule" size="0.045 0.075" pos="0.01 0 -0.075" quat="1 0 0 0" />
              <geom name="left_linkage_brace_collision" type="capsule" size="0.03 0.04" pos="0.01 0 -0.24" quat="1 0 0 0" />
              <body name="left_ankle_pitch_link" pos="0 -9.4e-05 -0.30001" quat="1 0 0 0">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053" mass="0.074" diaginertia="1.89e-05 1.40805e-05 6.9195e-06" />
                <joint name="left_ankle_pitch_joint" type="hinge" axis="0 1 0" range="-0.87267 0.5236" armature="0.00721945" actuatorfrcrange="-50 50" />
                <body name="left_ankle_roll_link" pos="0 0 -0.017558" quat="1 0 0 0">
                  <inertial pos="0.026505 0 -0.016425" quat="-0.0004811 0.7284817 -0.000619 0.6850648" mass="0.608" diaginertia="0.00167218 0.0016161 0.000217621" />
                  <joint name="left_ankle_roll_joint" type="hinge" axis="1 0 0" range="-0.2618 0.2618" armature="0.00721945" actuatorfrcrange="-50 50" />
                  <geom name="left_foot1_collision" type="capsule" size="0.01 0.025005" pos="0.075 -0.0265 -0.025" quat="0.707107 -0.014139 0.706965 0" />
                  <geom name="left_foot2_collision" type="capsule" size="0.01 0.0835" pos="0.0395 -0.018 -0.025" quat="0.707107 0 -0.707107 0" />
                  <geom name="left_foot3_collision" type="capsule" size="0.01 0.091" pos="0.039 -0.01 -0.025" quat="0.707107 0 -0.707107 0" />
                  <geom name="left_foot4_collision" type="capsule" size="0.01 0.093" pos="0.039 0 -0.025" quat="0.707107 0 -0.707107 0" />
                  <geom name="left_foot5_collision" type="capsule" size="0.01 0.091" pos="0.039 0.01 -0.025" quat="0.707107 0 -0.707107 0" />
                  <geom name="left_foot6_collision" type="capsule" size="0.01 0.0835" pos="0.0395 0.018 -0.025" quat="0.707107 0 -0.707107 0" />
                  <geom name="left_foot7_collision" type="capsule" size="0.01 0.025" pos="0.075 0.026 -0.025" quat="0.707107 0 0.707107 0" />
                  <site name="left_foot" pos="0.04 0 -0.037" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip_pitch_link" pos="0 -0.064452 -0.1027" quat="1 0 0 0">
        <inertial pos="0.002741 -0.047791 -0.02606" quat="0.9548625 -0.2939641 0.0302556 -0.030122" mass="1.35" diaginertia="0.00181517 0.00153422 0.00116212" />
        <joint name="right_hip_pitch_joint" type="hinge" axis="0 1 0" range="-2.5307 2.8798" armature="0.01017752" actuatorfrcrange="-88 88" />
        <body name="right_hip_roll_link" pos="0 -0.052 -0.030465" quat="0.9961787 0 -0.0873386 0">
          <inertial pos="0.029812 0.001045 -0.087934" quat="0.9778078 1.97e-05 0.205576 0.0403793" mass="1.52" diaginertia="0.00254986 0.00241169 0.00148755" />
          <joint name="right_hip_roll_joint" type="hinge" axis="1 0 0" range="-2.9671 0.5236" armature="0.02510193" actuatorfrcrange="-139 139" />
          <geom name="right_hip_collision" type="capsule" size="0.06 0.04" pos="0.02 0 -0.04" quat="1 0 0 0" />
          <body name="right_hip_yaw_link" pos="0.025001 0 -0.12412" quat="1 0 0 0">
            <inertial pos="-0.057709 0.010981 -0.15078" quat="0.7511809 0.223482 0.15832 0.6005979" mass="1.702" diaginertia="0.00776166 0.00717575 0.00160139" />
            <joint name="right_hip_yaw_joint" type="hinge" axis="0 0 1" range="-2.7576 2.7576" armature="0.01017752" actuatorfrcrange="-88 88" />
            <geom name="right_thigh_collision" type="capsule" size="0.055 0.076158" pos="-0.03 0 -0.1" quat="0.979578 0 0.201066 0" />
            <body name="right_knee_link" pos="-0.078273 -0.002149 -0.17734" quat="0.9961787 0 0.0873386 0">
              <inertial pos="0.005457 -0.003964 -0.12074" quat="0.9234389 0.0345276 0.0116333 -0.382012" mass="1.932" diaginertia="0.011374 0.0112843 0.00146452" />
              <joint name="right_knee_joint" type="hinge" axis="0 1 0" range="-0.087267 2.8798" armature="0.02510193" actuatorfrcrange="-139 139" />
              <geom name="right_shin_collision" type="capsule" size="0.045 0.075" pos="0.01 0 -0.075" quat="1 0 0 0" />
              <geom name="right_linkage_brace_collision" type="capsule" size="0.03 0.04" pos="0.01 0 -0.24" quat="1 0 0 0" />
              <body name="right_ankle_pitch_link" pos="0 9.4e-05 -0.30001" quat="1 0 0 0">
                <inertial pos="-0.007269 0 0.011137" quat="0.603053 0.369225 0.369225 0.603053" mass="0.074" diaginertia="1.89e-05 1.40805e-05 6.9195e-06" />
                <joint name="right_ankle_pitch_joint" type="hinge" axis="0 1 0" range="-0.87267 0.5236" armature="0.00721945" actuatorfrcrange="-50 50" />
                <body name="right_ankle_roll_link" pos="0 0 -0.017558" quat="1 0 0 0">
                  <inertial pos="0.026505 0 -0.016425" quat="0.0004811 0.7284817 0.000619 0.6850648" mass="0.608" diaginertia="0.00167218 0.0016161 0.000217621" />
                  <joint name="right_ankle_roll_joint" type="hinge" axis="1 0 0" range="-0.2618 0.2618" armature="0.00721945" actuatorfrcrange="-50 50" />
                  <geom name="right_foot1_collision" type="capsule" size="0.01 0.025" pos="0.075 -0.026 -0.025" quat="0.707107 0 0.707107 0" />
                  <geom name="right_foot2_collision" type="capsule" size="0.01 0.0835" pos="0.0395 -0.018 -0.025" quat="0.707107 0 -0.707107 0" />
                  <geom name="right_foot3_collision" type="capsule" size="0.01 0.091" pos="0.039 -0.01 -0.025" quat="0.707107 0 -0.707107 0" />
                  <geom name="right_foot4_collision" type="capsule" size="0.01 0.093" pos="0.039 0 -0.025" quat="0.707107 0 -0.707107 0" />
                  <geom name="right_foot5_collision" type="capsule" size="0.01 0.091" pos="0.039 0.01 -0.025" quat="0.707107 0 -0.707107 0" />
                  <geom name="right_foot6_collision" type="capsule" size="0.01 0.0835" pos="0.0395 0.018 -0.025" quat="0.707107 0 -0.707107 0" />
                  <geom name="right_foot7_collision" type="capsule" size="0.01 0.025" pos="0.075 0.026 -0.025" quat="0.707107 0 0.707107 0" />
                  <site name="right_foot" pos="0.04 0 -0.037" />
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="waist_yaw_link" pos="0 0 0" quat="1 0 0 0">
        <inertial pos="0.003494 0.000233 0.018034" quat="0.289697 0.591001 -0.337795 0.672821" mass="0.214" diaginertia="0.000163531 0.000107714 0.000102205" />
        <joint name="waist_yaw_joint" type="hinge" axis="0 0 1" range="-2.618 2.618" armature="0.01017752" actuatorfrcrange="-88 88" />
        <body name="waist_roll_link" pos="-0.003964 0 0.044" quat="1 0 0 0">
          <inertial pos="0 2.3e-05 0" quat="0.5 0.5 -0.5 0.5" mass="0.086" diaginertia="8.245e-06 7.079e-06 6.339e-06" />
          <joint name="waist_roll_joint" type="hinge" axis="1 0 0" range="-0.52 0.52" armature="0.00721945" actuatorfrcrange="-50 50" />
          <body name="torso_link" pos="0 0 0" quat="1 0 0 0">
            <inertial pos="0.002032 0.00034 0.184568" quat="0.9998026 -6.03e-05 0.0198256 0.0013199" mass="7.818" diaginertia="0.121847 0.109825 0.0273735" />
            <joint name="waist_pitch_joint" type="hinge" axis="0 1 0" range="-0.52 0.52" armature="0.00721945" actuatorfrcrange="-50 50" />
            <geom name="torso_collision" type="capsule" size="0.09 0.06" pos="0.01 0 0.14" quat="0 1 0 0" />
            <geom name="head_collision" type="sphere" size="0.06" pos="0 0 0.43" quat="1 0 0 0" />
            <site name="imu_in_torso" pos="-0.03959 -0.00224 0.14792" />
            <body name="left_shoulder_pitch_link" pos="0.003956 0.10022 0.24778" quat="0.9902641 0.139201 1.39e-05 -9.87e-05">
              <inertial pos="0 0.035892 -0.011628" quat="0.6541519 0.0130458 -0.326267 0.6822499" mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394" />
              <joint name="left_shoulder_pitch_joint" type="hinge" axis="0 1 0" range="-3.0892 2.6704" armature="0.003609725" actuatorfrcrange="-25 25" />
              <body name="left_shoulder_roll_link" pos="0 0.038 -0.013831" quat="0.9902682 -0.139172 0 0">
                <inertial pos="-0.000227 0.00727 -0.063243" quat="0.701256 -0.0196223 -0.0071032 0.712604" mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977" />
                <joint name="left_shoulder_roll_joint" type="hinge" axis="1 0 0" range="-1.5882 2.2515" armature="0.003609725" actuatorfrcrange="-25 25" />
                <body name="left_shoulder_yaw_link" pos="0 0.00624 -0.1032" quat="1 0 0 0">
                  <inertial pos="0.010773 -0.002949 -0.072009" quat="0.7168787 -0.0964829 -0.0679942 0.6871337" mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661" />
                  <joint name="left_shoulder_yaw_joint" type="hinge" axis="0 0 1" range="-2.618 2.618" armature="0.003609725" actuatorfrcrange="-25 25" />
                  <geom name="left_shoulder_yaw_collision" type="capsule" size="0.035 0.065" pos="0 0 -0.015" quat="0 1 0 0" />
                  <body name="left_elbow_link" pos="0.015783 0 -0.080518" quat="1 0 0 0">
                    <inertial pos="0.064956 0.004454 -0.010062" quat="0.5417652 0.6361323 0.3888212 0.3881292" mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353" />
                    <joint name="left_elbow_joint" type="hinge" axis="0 1 0" range="-1.0472 2.0944" armature="0.003609725" actuatorfrcrange="-25 25" />
                    <geom name="left_elbow_yaw_collision" type="capsule" size="0.035 0.045" pos="0.035 0 -0.01" quat="0.707107 0 -0.707107 0" />
                    <body name="left_wrist_roll_link" pos="0.1 0.001888 -0.01" quat="1 0 0 0">
                      <inertial pos="0.017139 0.000538 0" quat="0.5753384 0.4116673 -0.5749064 0.4110943" mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05" />
                      <joint name="left_wrist_roll_joint" type="hinge" axis="1 0 0" range="-1.97222 1.97222" armature="0.003609725" actuatorfrcrange="-25 25" />
                      <body name="left_wrist_pitch_link" pos="0.038 0 0" quat="1 0 0 0">
                        <inertial pos="0.023 -0.001117 -0.001117" quat="0.2499978 0.6613625 0.2930358 0.6436076" mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648" />
                        <joint name="left_wrist_pitch_joint" type="hinge" axis="0 1 0" range="-1.61443 1.61443" armature="0.00425" actuatorfrcrange="-5 5" />
                        <geom name="left_wrist_collision" type="capsule" size="0.035 0.035" pos="0.025 0 0" quat="0.707107 0 -0.707107 0" />
                        <body name="left_wrist_yaw_link" pos="0.046 0 0" quat="1 0 0 0">
                          <inertial pos="0.070824 0.000192 0.001617" quat="0.5105708 0.5262948 0.4680779 0.4931879" mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566" />
                          <joint name="left_wrist_yaw_joint" type="hinge" axis="0 0 1" range="-1.61443 1.61443" armature="0.00425" actuatorfrcrange="-5 5" />
                          <geom name="left_hand_collision" type="capsule" size="0.035 0.041231" pos="0.11 -0.01 0" quat="0.707107 -0.171499 -0.685994 0" />
                          <site name="left_palm" pos="0.08 0 0" />
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
            <body name="right_shoulder_pitch_link" pos="0.003956 -0.10021 0.24778" quat="0.9902641 -0.139201 1.39e-05 9.87e-05">
              <inertial pos="0 -0.035892 -0.011628" quat="0.6822499 -0.326267 0.0130458 0.6541519" mass="0.718" diaginertia="0.000465864 0.000432842 0.000406394" />
              <joint name="right_shoulder_pitch_joint" type="hinge" axis="0 1 0" range="-3.0892 2.6704" armature="0.003609725" actuatorfrcrange="-25 25" />
              <body name="right_shoulder_roll_link" pos="0 -0.038 -0.013831" quat="0.9902682 0.139172 0 0">
                <inertial pos="-0.000227 -0.00727 -0.063243" quat="0.712604 -0.0071032 -0.0196223 0.701256" mass="0.643" diaginertia="0.000691311 0.000618011 0.000388977" />
                <joint name="right_shoulder_roll_joint" type="hinge" axis="1 0 0" range="-2.2515 1.5882" armature="0.003609725" actuatorfrcrange="-25 25" />
                <body name="right_shoulder_yaw_link" pos="0 -0.00624 -0.1032" quat="1 0 0 0">
                  <inertial pos="0.010773 0.002949 -0.072009" quat="0.6871337 -0.0679942 -0.0964829 0.7168787" mass="0.734" diaginertia="0.00106187 0.00103217 0.000400661" />
                  <joint name="right_shoulder_yaw_joint" type="hinge" axis="0 0 1" range="-2.618 2.618" armature="0.003609725" actuatorfrcrange="-25 25" />
                  <geom name="right_shoulder_yaw_collision" type="capsule" size="0.035 0.065" pos="0 0 -0.015" quat="0 1 0 0" />
                  <body name="right_elbow_link" pos="0.015783 0 -0.080518" quat="1 0 0 0">
                    <inertial pos="0.064956 -0.004454 -0.010062" quat="0.3881292 0.3888212 0.6361323 0.5417652" mass="0.6" diaginertia="0.000443035 0.000421612 0.000259353" />
                    <joint name="right_elbow_joint" type="hinge" axis="0 1 0" range="-1.0472 2.0944" armature="0.003609725" actuatorfrcrange="-25 25" />
                    <geom name="right_elbow_yaw_collision" type="capsule" size="0.035 0.045" pos="0.035 0 -0.01" quat="0.707107 0 -0.707107 0" />
                    <body name="right_wrist_roll_link" pos="0.1 -0.001888 -0.01" quat="1 0 0 0">
                      <inertial pos="0.017139 -0.000538 0" quat="0.4116673 0.5753384 -0.4110943 0.5749064" mass="0.085445" diaginertia="5.48211e-05 4.96646e-05 3.57798e-05" />
                      <joint name="right_wrist_roll_joint" type="hinge" axis="1 0 0" range="-1.97222 1.97222" armature="0.003609725" actuatorfrcrange="-25 25" />
                      <body name="right_wrist_pitch_link" pos="0.038 0 0" quat="1 0 0 0">
                        <inertial pos="0.023 0.001117 -0.001117" quat="0.6436076 0.2930358 0.6613625 0.2499978" mass="0.48405" diaginertia="0.000430353 0.000429873 0.000164648" />
                        <joint name="right_wrist_pitch_joint" type="hinge" axis="0 1 0" range="-1.61443 1.61443" armature="0.00425" actuatorfrcrange="-5 5" />
                        <geom name="right_wrist_collision" type="capsule" size="0.035 0.035" pos="0.025 0 0" quat="0.707107 0 -0.707107 0" />
                        <body name="right_wrist_yaw_link" pos="0.046 0 0" quat="1 0 0 0">
                          <inertial pos="0.070824 -0.000192 0.001617" quat="0.4931879 0.4680779 0.5262948 0.5105708" mass="0.254576" diaginertia="0.000646113 0.000559993 0.000147566" />
                          <joint name="right_wrist_yaw_joint" type="hinge" axis="0 0 1" range="-1.61443 1.61443" armature="0.00425" actuatorfrcrange="-5 5" />
                          <geom name="right_hand_collision" type="capsule" size="0.035 0.041231" pos="0.11 0.01 0" quat="0.707107 0.171499 -0.685994 0" />
                          <site name="right_palm" pos="0.08 0 0" />
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="pelvis" body2="left_hip_roll_link" />
    <exclude body1="pelvis" body2="left_hip_yaw_link" />
    <exclude body1="left_elbow_link" body2="left_wrist_pitch_link" />
    <exclude body1="left_elbow_link" body2="left_wrist_yaw_link" />
    <exclude body1="pelvis" body2="right_hip_roll_link" />
    <exclude body1="pelvis" body2="right_hip_yaw_link" />
    <exclude body1="right_elbow_link" body2="right_wrist_pitch_link" />
    <exclude body1="right_elbow_link" body2="right_wrist_yaw_link" />
  </contact>
  <actuator>
    <position name="left_hip_pitch" joint="left_hip_pitch_joint" kp="40.1792" kv="2.55789" forcerange="-88 88" ctrlrange="-2.5307 2.8798" />
    <position name="left_hip_roll" joint="left_hip_roll_joint" kp="99.0984" kv="6.3088" forcerange="-139 139" ctrlrange="-0.5236 2.9671" />
    <position name="left_hip_yaw" joint="left_hip_yaw_joint" kp="40.1792" kv="2.55789" forcerange="-88 88" ctrlrange="-2.7576 2.7576" />
    <position name="left_knee" joint="left_knee_joint" kp="99.0984" kv="6.3088" forcerange="-139 139" ctrlrange="-0.087267 2.8798" />
    <position name="left_ankle_pitch" joint="left_ankle_pitch_joint" kp="28.5012" kv="1.81445" forcerange="-50 50" ctrlrange="-0.87267 0.5236" />
    <position name="left_ankle_roll" joint="left_ankle_roll_joint" kp="28.5012" kv="1.81445" forcerange="-50 50" ctrlrange="-0.2618 0.2618" />
    <position name="right_hip_pitch" joint="right_hip_pitch_joint" kp="40.1792" kv="2.55789" forcerange="-88 88" ctrlrange="-2.5307 2.8798" />
    <position name="right_hip_roll" joint="right_hip_roll_joint" kp="99.0984" kv="6.3088" forcerange="-139 139" ctrlrange="-2.9671 0.5236" />
    <position name="right_hip_yaw" joint="right_hip_yaw_joint" kp="40.1792" kv="2.55789" forcerange="-88 88" ctrlrange="-2.7576 2.7576" />
    <position name="right_knee" joint="right_knee_joint" kp="99.0984" kv="6.3088" forcerange="-139 139" ctrlrange="-0.087267 2.8798" />
    <position name="right_ankle_pitch" joint="right_ankle_pitch_joint" kp="28.5012" kv="1.81445" forcerange="-50 50" ctrlrange="-0.87267 0.5236" />
    <position name="right_ankle_roll" joint="right_ankle_roll_joint" kp="28.5012" kv="1.81445" forcerange="-50 50" ctrlrange="-0.2618 0.2618" />
    <position name="waist_yaw" joint="waist_yaw_joint" kp="40.1792" kv="2.55789" forcerange="-88 88" ctrlrange="-2.618 2.618" />
    <position name="waist_roll" joint="waist_roll_joint" kp="28.5012" kv="1.81445" forcerange="-50 50" ctrlrange="-0.52 0.52" />
    <position name="waist_pitch" joint="waist_pitch_joint" kp="28.5012" kv="1.81445" forcerange="-50 50" ctrlrange="-0.52 0.52" />
    <position name="left_shoulder_pitch" joint="left_shoulder_pitch_joint" kp="14.2506" kv="0.907223" forcerange="-25 25" ctrlrange="-3.0892 2.6704" />
    <position name="left_shoulder_roll" joint="left_shoulder_roll_joint" kp="14.2506" kv="0.907223" forcerange="-25 25" ctrlrange="-1.5882 2.2515" />
    <position name="left_shoulder_yaw" joint="left_shoulder_yaw_joint" kp="14.2506" kv="0.907223" forcerange="-25 25" ctrlrange="-2.618 2.618" />
    <position name="left_elbow" joint="left_elbow_joint" kp="14.2506" kv="0.907223" forcerange="-25 25" ctrlrange="-1.0472 2.0944" />
    <position name="left_wrist_roll" joint="left_wrist_roll_joint" kp="14.2506" kv="0.907223" forcerange="-25 25" ctrlrange="-1.97222 1.97222" />
    <position name="left_wrist_pitch" joint="left_wrist_pitch_joint" kp="16.7783" kv="1.06814" forcerange="-5 5" ctrlrange="-1.61443 1.61443" />
    <position name="left_wrist_yaw" joint="left_wrist_yaw_joint" kp="16.7783" kv="1.06814" forcerange="-5 5" ctrlrange="-1.61443 1.61443" />
    <position name="right_shoulder_pitch" joint="right_shoulder_pitch_joint" kp="14.2506" kv="0.907223" forcerange="-25 25" ctrlrange="-3.0892 2.6704" />
    <position name="right_shoulder_roll" joint="right_shoulder_roll_joint" kp="14.2506" kv="0.907223" forcerange="-25 25" ctrlrange="-2.2515 1.5882" />
    <position name="right_shoulder_yaw" joint="right_shoulder_yaw_joint" kp="14.2506" kv="0.907223" forcerange="-25 25" ctrlrange="-2.618 2.618" />
    <position name="right_elbow" joint="right_elbow_joint" kp="14.2506" kv="0.907223" forcerange="-25 25" ctrlrange="-1.0472 2.0944" />
    <position name="right_wrist_roll" joint="right_wrist_roll_joint" kp="14.2506" kv="0.907223" forcerange="-25 25" ctrlrange="-1.97222 1.97222" />
    <position name="right_wrist_pitch" joint="right_wrist_pitch_joint" kp="16.7783" kv="1.06814" forcerange="-5 5" ctrlrange="-1.61443 1.61443" />
    <position name="right_wrist_yaw" joint="right_wrist_yaw_joint" kp="16.7783" kv="1.06814" forcerange="-5 5" ctrlrange="-1.61443 1.61443" />
  </actuator>
  <keyframe>
    <key name="home" qpos="0 0 0.783675 1 0 0 0 -0.1 0 0 0.3 -0.2 0 -0.1 0 0 0.3 -0.2 0 0 0 0 0.2 0.2 0 1.28 0 0 0 0.2 -0.2 0 1.28 0 0 0" ctrl="-0.1 0 0 0.3 -0.2 0 -0.1 0 0 0.3 -0.2 0 0 0 0 0.2 0.2 0 1.28 0 0 0 0.2 -0.2 0 1.28 0 0 0" />
  </keyframe>
</mujoco>
