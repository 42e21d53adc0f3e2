<launch>
  <!-- propeml_node with config/propeml.yaml plus an optional site/mission file (robots, radios). -->
  <arg name="config" default="$(find propeml)/config/propeml.yaml"/>
  <arg name="robots_config" default="" doc="a yaml with robots / static_radios / frames (e.g. from mission_to_bag --params)"/>
  <arg name="models_directory" default="" doc="starting models (propeml_eval with save-models DIR); empty: untrained"/>
  <arg name="output" default="screen"/>
  <node pkg="propeml" type="propeml_node" name="propeml" output="$(arg output)" required="true">
    <rosparam command="load" file="$(arg config)"/>
    <rosparam command="load" file="$(arg robots_config)" if="$(eval robots_config != '')"/>
    <param name="learning/models_directory" value="$(arg models_directory)"/>
  </node>
</launch>
