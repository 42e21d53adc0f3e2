<scene version="2.1.0">
  <bsdf type="itu-radio-material" id="mat-concrete"><string name="type" value="concrete"/><float name="thickness" value="0.5"/></bsdf>
  <bsdf type="itu-radio-material" id="mat-metal"><string name="type" value="metal"/><float name="thickness" value="0.5"/></bsdf>
  <shape type="ply" id="mesh-solid-concrete"><string name="filename" value="meshes/concrete.ply"/><boolean name="face_normals" value="true"/><ref id="mat-concrete" name="bsdf"/></shape>
  <shape type="ply" id="mesh-solid-metal"><string name="filename" value="meshes/metal.ply"/><boolean name="face_normals" value="true"/><ref id="mat-metal" name="bsdf"/></shape>
</scene>
