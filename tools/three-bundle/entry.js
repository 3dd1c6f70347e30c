export { WebGLRenderer, Scene, PerspectiveCamera, OrthographicCamera, Color, Vector3, Matrix4, Quaternion,
  Mesh, MeshStandardMaterial, MeshBasicMaterial, MeshLambertMaterial, CylinderGeometry, SphereGeometry, BoxGeometry, CapsuleGeometry,
  PlaneGeometry, BufferGeometry, Float32BufferAttribute, BufferAttribute, Line, LineBasicMaterial, LineDashedMaterial, Points, PointsMaterial,
  AmbientLight, DirectionalLight, HemisphereLight, GridHelper, AxesHelper, Group, Object3D, DoubleSide, Box3, Sphere,
  SRGBColorSpace } from 'three';
export { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
