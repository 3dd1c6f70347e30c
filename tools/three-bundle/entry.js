// The parts of three.js armplan's viewer (armplan/io/viewer_assets/viewer.js) uses, exposed as
// the global THREE by build.sh. Add a name here when viewer.js needs another class.
export {
  WebGLRenderer, Scene, PerspectiveCamera, Color, Vector3, Matrix4,
  Mesh, MeshStandardMaterial, DoubleSide,
  CylinderGeometry, SphereGeometry, BoxGeometry, CapsuleGeometry, PlaneGeometry,
  BufferGeometry, BufferAttribute, Line, LineBasicMaterial, LineDashedMaterial,
  HemisphereLight, DirectionalLight, GridHelper, AxesHelper,
} from 'three';
export { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
