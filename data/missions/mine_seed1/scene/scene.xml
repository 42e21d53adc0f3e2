<scene version="2.1.0">
  <bsdf type="itu-radio-material" id="mat-marble"><string name="type" value="marble"/><float name="thickness" value="0.5"/></bsdf>
  <shape type="ply" id="mesh-solid-marble"><string name="filename" value="meshes/marble.ply"/><boolean name="face_normals" value="true"/><ref id="mat-marble" name="bsdf"/></shape>
</scene>
