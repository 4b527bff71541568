<!-- The LEAP hand (right), from MuJoCo Menagerie's leap_hand/right_hand.xml (MIT licence: LICENSE
     beside this file). Changed for cfjax: the visual meshes are left out (the collision geoms are drawn
     instead), the fingertip meshes are read from this folder, and the sensors are left out. The
     kinematics, inertias, collision geoms, contact filters, joint limits and actuators are Menagerie's. -->
<mujoco model="leap_rh">
  <compiler angle="radian"/>
  <option integrator="implicitfast" cone="elliptic" impratio="100"/>

  <asset>
    <material name="black" rgba="0.2 0.2 0.2 1"/>
    <material name="white" rgba="1 1 1 1"/>
    <mesh name="tip" file="tip.obj"/>
    <mesh name="thumb_tip" file="thumb_tip.obj"/>
  </asset>

  <default>
    <!-- constraint stiffness -->
    <geom solimp="0.999 0.999 0.001 0.0001 1" solref="0.0001 1" friction=".2"/>

    <!-- actuator defaults -->
    <position kp="3.0" kv="0.01"/>
    <joint damping="0.03" frictionloss="0.001"/>

    <!-- geom class defaults -->
    <default class="collision">
      <geom material="black"/>
    </default>
    <default class="tip">
      <geom type="mesh" mesh="tip" friction="0.5" material="white"/>
    </default>
    <default class="thumb_tip">
      <geom type="mesh" mesh="thumb_tip" friction="0.5" material="white"/>
    </default>

    <!-- joint class defaults -->
    <default class="mcp">
      <joint pos="0 0 0" axis="0 0 -1" limited="true" range="-0.314 2.23"/>
      <position ctrlrange="-0.314 2.23"/>
    </default>
    <default class="rot">
      <joint pos="0 0 0" axis="0 0 -1" limited="true" range="-1.047 1.047"/>
      <position ctrlrange="-1.047 1.047"/>
    </default>
    <default class="pip">
      <joint pos="0 0 0" axis="0 0 -1" limited="true" range="-0.506 1.885"/>
      <position ctrlrange="-0.506 1.885"/>
    </default>
    <default class="dip">
      <joint pos="0 0 0" axis="0 0 -1" limited="true" range="-0.366 2.042"/>
      <position ctrlrange="-0.366 2.042"/>
    </default>
    <default class="thumb_cmc">
      <joint pos="0 0 0" axis="0 0 -1" limited="true" range="-0.349 2.094"/>
      <position ctrlrange="-0.349 2.094"/>
    </default>
    <default class="thumb_axl">
      <joint pos="0 0 0" axis="0 0 -1" limited="true" range="-0.349 2.094"/>
      <position ctrlrange="-0.349 2.094"/>
    </default>
    <default class="thumb_mcp">
      <joint pos="0 0 0" axis="0 0 -1" limited="true" range="-0.47 2.443"/>
      <position ctrlrange="-0.47 2.443"/>
    </default>
    <default class="thumb_ipl">
      <joint pos="0 0 0" axis="0 0 -1" limited="true" range="-1.34 1.88"/>
      <position ctrlrange="-1.34 1.88"/>
    </default>
  </default>

  <!-- collision filtering -->
  <contact>
    <!-- filter the palm from all other finger bodies except the tips -->
    <exclude body1="palm" body2="if_bs"/>
    <exclude body1="palm" body2="mf_bs"/>
    <exclude body1="palm" body2="rf_bs"/>
    <exclude body1="palm" body2="th_mp"/>

    <exclude body1="palm" body2="if_px"/>
    <exclude body1="palm" body2="mf_px"/>
    <exclude body1="palm" body2="rf_px"/>
    <exclude body1="palm" body2="th_bs"/>

    <exclude body1="palm" body2="if_md"/>
    <exclude body1="palm" body2="mf_md"/>
    <exclude body1="palm" body2="rf_md"/>
    <exclude body1="palm" body2="th_px"/>

    <!-- none of the base fingertip geoms can touch each other -->
    <exclude body1="if_bs" body2="mf_bs"/>
    <exclude body1="if_bs" body2="rf_bs"/>
    <exclude body1="mf_bs" body2="rf_bs"/>

    <exclude body1="th_mp" body2="if_bs"/>
    <exclude body1="th_mp" body2="mf_bs"/>
    <exclude body1="th_mp" body2="rf_bs"/>
  </contact>

  <actuator>
    <position name="if_mcp_act" joint="if_mcp" class="mcp"/>
    <position name="if_rot_act" joint="if_rot" class="rot"/>
    <position name="if_pip_act" joint="if_pip" class="pip"/>
    <position name="if_dip_act" joint="if_dip" class="dip"/>
    <position name="mf_mcp_act" joint="mf_mcp" class="mcp"/>
    <position name="mf_rot_act" joint="mf_rot" class="rot"/>
    <position name="mf_pip_act" joint="mf_pip" class="pip"/>
    <position name="mf_dip_act" joint="mf_dip" class="dip"/>
    <position name="rf_mcp_act" joint="rf_mcp" class="mcp"/>
    <position name="rf_rot_act" joint="rf_rot" class="rot"/>
    <position name="rf_pip_act" joint="rf_pip" class="pip"/>
    <position name="rf_dip_act" joint="rf_dip" class="dip"/>
    <position name="th_cmc_act" joint="th_cmc" class="thumb_cmc"/>
    <position name="th_axl_act" joint="th_axl" class="thumb_axl"/>
    <position name="th_mcp_act" joint="th_mcp" class="thumb_mcp"/>
    <position name="th_ipl_act" joint="th_ipl" class="thumb_ipl"/>
  </actuator>

  <worldbody>
    <body name="palm" pos="0 0 0.1" quat="0 1 0 0">
      <inertial pos="-0.049542 -0.042914 -0.010227" quat="0.565586 0.427629 -0.574956 0.408254" mass="0.237"
        diaginertia="0.000407345 0.000304759 0.000180736"/>
      <geom name="palm_collision_1" size="0.011 0.013 0.017" pos="-0.009 0.008 -0.011" type="box" class="collision"/>
      <geom name="palm_collision_2" size="0.011 0.013 0.017" pos="-0.009 -0.037 -0.011" type="box" class="collision"/>
      <geom name="palm_collision_3" size="0.011 0.013 0.017" pos="-0.009 -0.082 -0.011" type="box" class="collision"/>
      <geom name="palm_collision_4" size="0.029 0.01 0.023" pos="-0.066 -0.078 -0.0115" quat="0.989016 0 0 -0.147806"
        type="box" class="collision"/>
      <geom name="palm_collision_5" size="0.01 0.06 0.015" pos="-0.03 -0.035 -0.003" type="box" class="collision"/>
      <geom name="palm_collision_6" size="0.005 0.06 0.01" pos="-0.032 -0.035 -0.024" quat="0.923956 0 0.382499 0"
        type="box" class="collision"/>
      <geom name="palm_collision_7" size="0.012 0.058 0.023" pos="-0.048 -0.033 -0.0115" type="box" class="collision"/>
      <geom name="palm_collision_8" size="0.022 0.026 0.023" pos="-0.078 -0.053 -0.0115" type="box" class="collision"/>
      <geom name="palm_collision_9" size="0.002 0.018 0.017" pos="-0.098 -0.009 -0.006" type="box" class="collision"/>
      <geom name="palm_collision_10" size="0.022 0.028 0.002" pos="-0.078 -0.003 0.01" type="box" class="collision"/>

      <body name="if_bs" pos="-0.007 0.023 -0.0187" quat="0.500003 0.5 0.5 -0.499997">
        <inertial pos="-0.022516 0.033882 0.016359" quat="0.388092 0.677951 -0.247713 0.573067" mass="0.044"
          diaginertia="1.74972e-05 1.61504e-05 7.21342e-06"/>
        <joint name="if_mcp" class="mcp"/>
        <geom name="if_bs_collision_1" size="0.01 0.003 0.017" pos="0 0.018 0.0147" type="box" class="collision"/>
        <geom name="if_bs_collision_2" size="0.014 0.02 0.01" pos="-0.027 0.042 0.015" type="box" class="collision"/>
        <geom name="if_bs_collision_3" size="0.017 0.003 0.01" pos="-0.0262 0.02 0.0146" type="box" class="collision"/>
        <geom name="if_bs_collision_4" size="0.01 0.012 0.004" pos="-0.0295 0.035 0.029" type="box" class="collision"/>
        <geom name="if_bs_collision_5" size="0.007 0.01 0.002" pos="0 0.005 0.03" type="box" class="collision"/>
        <geom name="if_bs_collision_6" size="0.007 0.01 0.002" pos="0 0.005 -0.001" type="box" class="collision"/>

        <body name="if_px" pos="-0.0122 0.0381 0.0145" quat="0.500003 -0.5 -0.499997 0.5">
          <inertial pos="0.0075 -0.0002 -0.011" quat="0 0.707107 0 0.707107" mass="0.032"
            diaginertia="4.8853e-06 4.3733e-06 3.0933e-06"/>
          <joint name="if_rot" class="rot"/>
          <geom name="if_px_collision" size="0.017 0.013 0.011" pos="0.0075 -0.0002 -0.011" type="box"
            class="collision"/>

          <body name="if_md" pos="0.015 0.0143 -0.013" quat="0.500003 0.5 -0.5 0.499997">
            <inertial pos="0.0054215 -0.029148 0.015" quat="0.687228 0.687228 0.166487 0.166487" mass="0.037"
              diaginertia="8.28004e-06 8.1598e-06 5.39516e-06"/>
            <joint name="if_pip" class="pip"/>
            <geom name="if_md_collision_1" size="0.008 0.003 0.013" pos="0 -0.02 0.015" type="box" class="collision"/>
            <geom name="if_md_collision_2" size="0.01 0.002 0.017" pos="0 -0.016 0.015" type="box" class="collision"/>
            <geom name="if_md_collision_3" size="0.007 0.01 0.002" pos="0 -0.0045 0.03" type="box" class="collision"/>
            <geom name="if_md_collision_4" size="0.007 0.01 0.002" pos="0 -0.0045 0" type="box" class="collision"/>
            <geom name="if_md_collision_5" size="0.017 0.011 0.013" pos="0.0075 -0.035 0.015" type="box"
              class="collision"/>

            <body name="if_ds" pos="0 -0.0361 0.0002">
              <inertial pos="-0.0008794 -0.027019 0.014594" quat="0.702905 0.710643 -0.0212937 -0.0214203" mass="0.016"
                diaginertia="3.71863e-06 3.02396e-06 1.6518e-06"/>
              <joint name="if_dip" class="dip"/>
              <geom name="if_ds_collision_1" size="0.01 0.003 0.015" pos="0 -0.017 0.015" type="box" class="collision"/>
              <geom name="if_ds_collision_2" size="0.007 0.011 0.002" pos="0 -0.006 0.03" type="box" class="collision"/>
              <geom name="if_ds_collision_3" size="0.007 0.011 0.002" pos="0 -0.006 -0.001" type="box"
                class="collision"/>

              <geom name="if_tip" class="tip"/>
            </body>
          </body>
        </body>
      </body>
      <body name="mf_bs" pos="-0.0071 -0.0224 -0.0187" quat="0.500003 0.5 0.5 -0.499997">
        <inertial pos="-0.022516 0.033882 0.016359" quat="0.388092 0.677951 -0.247713 0.573067" mass="0.044"
          diaginertia="1.74972e-05 1.61504e-05 7.21342e-06"/>
        <joint name="mf_mcp" class="mcp"/>
        <geom name="mf_bs_collision_1" size="0.01 0.003 0.017" pos="0 0.018 0.0147" type="box" class="collision"/>
        <geom name="mf_bs_collision_2" size="0.014 0.02 0.01" pos="-0.027 0.042 0.015" type="box" class="collision"/>
        <geom name="mf_bs_collision_3" size="0.017 0.003 0.01" pos="-0.0262 0.02 0.0146" type="box" class="collision"/>
        <geom name="mf_bs_collision_4" size="0.01 0.012 0.004" pos="-0.0295 0.035 0.029" type="box" class="collision"/>
        <geom name="mf_bs_collision_5" size="0.007 0.01 0.002" pos="0 0.005 0.03" type="box" class="collision"/>
        <geom name="mf_bs_collision_6" size="0.007 0.01 0.002" pos="0 0.005 -0.001" type="box" class="collision"/>

        <body name="mf_px" pos="-0.0122 0.0381 0.0145" quat="0.500003 -0.5 -0.499997 0.5">
          <inertial pos="0.0075 -0.0002 -0.011" quat="0 0.707107 0 0.707107" mass="0.032"
            diaginertia="4.8853e-06 4.3733e-06 3.0933e-06"/>
          <joint name="mf_rot" class="rot"/>
          <geom name="mf_px_collision" size="0.017 0.013 0.011" pos="0.0075 -0.0002 -0.011" type="box"
            class="collision"/>

          <body name="mf_md" pos="0.015 0.0143 -0.013" quat="0.500003 0.5 -0.5 0.499997">
            <inertial pos="0.0054215 -0.029148 0.015" quat="0.687228 0.687228 0.166487 0.166487" mass="0.037"
              diaginertia="8.28004e-06 8.1598e-06 5.39516e-06"/>
            <joint name="mf_pip" class="pip"/>
            <geom name="mf_md_collision_1" size="0.008 0.003 0.013" pos="0 -0.02 0.015" type="box" class="collision"/>
            <geom name="mf_md_collision_2" size="0.01 0.002 0.017" pos="0 -0.016 0.015" type="box" class="collision"/>
            <geom name="mf_md_collision_3" size="0.007 0.01 0.002" pos="0 -0.0045 0.03" type="box" class="collision"/>
            <geom name="mf_md_collision_4" size="0.007 0.01 0.002" pos="0 -0.0045 0" type="box" class="collision"/>
            <geom name="mf_md_collision_5" size="0.017 0.011 0.013" pos="0.0075 -0.035 0.015" type="box"
              class="collision"/>

            <body name="mf_ds" pos="0 -0.0361 0.0002">
              <inertial pos="-0.0008794 -0.027019 0.014594" quat="0.702905 0.710643 -0.0212937 -0.0214203" mass="0.016"
                diaginertia="3.71863e-06 3.02396e-06 1.6518e-06"/>
              <joint name="mf_dip" class="dip"/>
              <geom name="mf_ds_collision_1" size="0.01 0.003 0.015" pos="0 -0.017 0.015" type="box" class="collision"/>
              <geom name="mf_ds_collision_2" size="0.007 0.011 0.002" pos="0 -0.006 0.03" type="box" class="collision"/>
              <geom name="mf_ds_collision_3" size="0.007 0.011 0.002" pos="0 -0.006 -0.001" type="box"
                class="collision"/>

              <geom name="mf_tip" class="tip"/>
            </body>
          </body>
        </body>
      </body>
      <body name="rf_bs" pos="-0.00709 -0.0678 -0.0187" quat="0.500003 0.5 0.5 -0.499997">
        <inertial pos="-0.022516 0.033882 0.016359" quat="0.388092 0.677951 -0.247713 0.573067" mass="0.044"
          diaginertia="1.74972e-05 1.61504e-05 7.21342e-06"/>
        <joint name="rf_mcp" class="mcp"/>
        <geom name="rf_bs_collision_1" size="0.01 0.003 0.017" pos="0 0.018 0.0147" type="box" class="collision"/>
        <geom name="rf_bs_collision_2" size="0.014 0.02 0.01" pos="-0.027 0.042 0.015" type="box" class="collision"/>
        <geom name="rf_bs_collision_3" size="0.017 0.003 0.01" pos="-0.0262 0.02 0.0146" type="box" class="collision"/>
        <geom name="rf_bs_collision_4" size="0.01 0.012 0.004" pos="-0.0295 0.035 0.029" type="box" class="collision"/>
        <geom name="rf_bs_collision_5" size="0.007 0.01 0.002" pos="0 0.005 0.03" type="box" class="collision"/>
        <geom name="rf_bs_collision_6" size="0.007 0.01 0.002" pos="0 0.005 -0.001" type="box" class="collision"/>

        <body name="rf_px" pos="-0.0122 0.0381 0.0145" quat="0.500003 -0.5 -0.499997 0.5">
          <inertial pos="0.0075 -0.0002 -0.011" quat="0 0.707107 0 0.707107" mass="0.032"
            diaginertia="4.8853e-06 4.3733e-06 3.0933e-06"/>
          <joint name="rf_rot" class="rot"/>
          <geom name="rf_px_collision" size="0.017 0.013 0.011" pos="0.0075 -0.0002 -0.011" type="box"
            class="collision"/>

          <body name="rf_md" pos="0.015 0.0143 -0.013" quat="0.500003 0.5 -0.5 0.499997">
            <inertial pos="0.0054215 -0.029148 0.015" quat="0.687228 0.687228 0.166487 0.166487" mass="0.037"
              diaginertia="8.28004e-06 8.1598e-06 5.39516e-06"/>
            <joint name="rf_pip" class="pip"/>
            <geom name="rf_md_collision_1" size="0.008 0.003 0.013" pos="0 -0.02 0.015" type="box" class="collision"/>
            <geom name="rf_md_collision_2" size="0.01 0.002 0.017" pos="0 -0.016 0.015" type="box" class="collision"/>
            <geom name="rf_md_collision_3" size="0.007 0.01 0.002" pos="0 -0.0045 0.03" type="box" class="collision"/>
            <geom name="rf_md_collision_4" size="0.007 0.01 0.002" pos="0 -0.0045 0" type="box" class="collision"/>
            <geom name="rf_md_collision_5" size="0.017 0.011 0.013" pos="0.0075 -0.035 0.015" type="box"
              class="collision"/>

            <body name="rf_ds" pos="0 -0.03609 0.0002">
              <inertial pos="-0.0008794 -0.027019 0.014594" quat="0.702905 0.710643 -0.0212937 -0.0214203" mass="0.016"
                diaginertia="3.71863e-06 3.02396e-06 1.6518e-06"/>
              <joint name="rf_dip" class="dip"/>
              <geom name="rf_ds_collision_1" size="0.01 0.003 0.015" pos="0 -0.017 0.015" type="box" class="collision"/>
              <geom name="rf_ds_collision_2" size="0.007 0.011 0.002" pos="0 -0.006 0.03" type="box" class="collision"/>
              <geom name="rf_ds_collision_3" size="0.007 0.011 0.002" pos="0 -0.006 -0.001" type="box"
                class="collision"/>

              <geom name="rf_tip" class="tip"/>
            </body>
          </body>
        </body>
      </body>

      <body name="th_mp" pos="-0.0693 -0.0012 -0.0216" quat="0.707109 0 0.707105 0">
        <inertial pos="0.0075 -0.0002 -0.011" quat="0 0.707107 0 0.707107" mass="0.032"
          diaginertia="4.8853e-06 4.3733e-06 3.0933e-06"/>
        <joint name="th_cmc" class="thumb_cmc"/>
        <geom name="th_mp_collision" size="0.017 0.013 0.011" pos="-0.0075 -0.0002 -0.011" type="box"
          class="collision"/>

        <body name="th_bs" pos="0 0.0143 -0.013" quat="0.500003 0.5 -0.5 0.499997">
          <inertial pos="0 0 -0.0070806" quat="0.707107 0.707107 0 0" mass="0.003"
            diaginertia="6.1932e-07 5.351e-07 2.1516e-07"/>
          <joint name="th_axl" class="thumb_axl"/>
          <geom name="th_bs_collision_1" size="0.009 0.0165 0.002" pos="0 0 -0.0015" type="box" class="collision"/>
          <geom name="th_bs_collision_2" size="0.007 0.002 0.01" pos="0 -0.015 -0.013" type="box" class="collision"/>
          <geom name="th_bs_collision_3" size="0.007 0.002 0.01" pos="0 0.015 -0.013" type="box" class="collision"/>

          <body name="th_px" pos="0 0.0145 -0.017" quat="0.707109 -0.707105 0 0">
            <inertial pos="-0.0020593 0.015912 -0.013733" quat="0.698518 0.697382 -0.104933 0.121324" mass="0.038"
              diaginertia="9.87104e-06 9.32653e-06 4.36203e-06"/>
            <joint name="th_mcp" class="thumb_mcp"/>
            <geom name="th_px_collision_1" size="0.01 0.02 0.012" pos="0 0.0105 -0.014" type="box" class="collision"/>
            <geom name="th_px_collision_2" size="0.01 0.002 0.016" pos="0 0.031 -0.015" type="box" class="collision"/>
            <geom name="th_px_collision_3" size="0.007 0.01 0.002" pos="0 0.042 0.001" type="box" class="collision"/>
            <geom name="th_px_collision_4" size="0.007 0.01 0.002" pos="0 0.042 -0.029" type="box" class="collision"/>
            <geom name="th_px_collision_5" size="0.005 0.012 0.009" pos="-0.0135 0.0175 -0.011656" type="box"
              class="collision"/>

            <body name="th_ds" pos="0 0.0466 0.0002" quat="1.32679e-06 0 0 1">
              <inertial pos="0.00096191 -0.024203 -0.014419" quat="0.35287 0.311272 -0.632839 0.614904" mass="0.049"
                diaginertia="2.08591e-05 2.0402e-05 4.71335e-06"/>
              <joint name="th_ipl" class="thumb_ipl"/>
              <geom name="th_ds_collision_1" size="0.01 0.018 0.012" pos="0 -0.0085 -0.015" type="box"
                class="collision"/>
              <geom name="th_ds_collision_2" size="0.01 0.002 0.015" pos="0 -0.029 -0.014" type="box"
                class="collision"/>
              <geom name="th_ds_collision_3" size="0.004 0.012 0.009" pos="0.015 -0.0175 -0.0115" type="box"
                class="collision"/>

              <geom name="th_tip" class="thumb_tip"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
