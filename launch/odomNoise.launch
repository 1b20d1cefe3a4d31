<launch>
  <!-- The odometry noise injector (odomNoise.py): /odom -> /odomNoise -->
  <arg name="seed" default="-1" doc="random seed; -1 = fresh at every start"/>
  <arg name="params" default="$(find ar_markers_correction)/config/odom_noise.yaml"/>
  <node pkg="ar_markers_correction" type="odomNoise.py" name="odomNoise" output="screen">
    <rosparam file="$(arg params)" command="load"/>
    <param name="seed" value="$(arg seed)"/>
  </node>
</launch>
