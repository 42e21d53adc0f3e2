<launch>
  <!-- The demo: a mission's rosbag (mission_to_bag) played into propeml_node,
       which starts from models trained elsewhere (propeml_eval with save-models)
       and adapts online. scripts/demo.sh runs it headless end to end.
       When the bag ends everything stops (the player is required) and the
       node writes its models and the final signal map (on_shutdown). -->
  <arg name="bag" doc="the mission's bag (mission_to_bag)"/>
  <arg name="robots_config" doc="its robots yaml (mission_to_bag --params)"/>
  <arg name="models_directory" default="" doc="starting models; empty: untrained"/>
  <arg name="out_dir" default="/tmp/propeml_demo" doc="where the node writes models and the top view at the end"/>
  <arg name="rate" default="1.0" doc="playback rate"/>
  <arg name="gui" default="false" doc="rviz with rviz/propeml.rviz"/>

  <param name="/use_sim_time" value="true"/>
  <include file="$(find propeml)/launch/propeml.launch">
    <arg name="robots_config" value="$(arg robots_config)"/>
    <arg name="models_directory" value="$(arg models_directory)"/>
  </include>
  <rosparam ns="propeml" subst_value="true">
    on_shutdown:
      models_directory: $(arg out_dir)/models_adapted
      top_view_png: $(arg out_dir)/signal_map.png
      signal_map_csv: $(arg out_dir)/signal_map.csv
  </rosparam>
  <node pkg="rosbag" type="play" name="player" required="true" output="log"
        args="--clock --quiet --wait-for-subscribers --rate $(arg rate) $(arg bag)"/>
  <node if="$(arg gui)" pkg="rviz" type="rviz" name="rviz" args="-d $(find propeml)/rviz/propeml.rviz"/>
</launch>
