<launch>
  <!-- propeml_node with config/propeml.yaml plus an optional site/mission file (robots, radios). -->
  <arg name="config" default="$(find propeml)/config/propeml.yaml"/>
  <arg name="robots_config" default="" doc="a yaml with robots / static_radios / frames (e.g. from mission_to_bag --params)"/>
  <arg name="models_directory" default="" doc="starting models (propeml_eval with save-models DIR); empty: untrained"/>
  <arg name="output" default="screen"/>
  <arg name="rss_topic" default="/rss" doc="propeml/RssMeasurement reports (the node subscribes to 'rss')"/>
  <arg name="relays_topic" default="/relays" doc="propeml/RelayAnnouncement (the node subscribes to 'relays')"/>
  <!-- Robots' clouds and poses: the node subscribes to <id>/points and <id>/pose (or <id>/odom),
       relative names; remap them here, e.g. <remap from="husky1/points" to="/husky1/velodyne_points"/>. -->
  <node pkg="propeml" type="propeml_node" name="propeml" output="$(arg output)" required="true">
    <remap from="rss" to="$(arg rss_topic)"/>
    <remap from="relays" to="$(arg relays_topic)"/>
    <rosparam command="load" file="$(arg config)"/>
    <rosparam command="load" file="$(arg robots_config)" if="$(eval robots_config != '')"/>
    <param name="learning/models_directory" value="$(arg models_directory)"/>
  </node>
</launch>
