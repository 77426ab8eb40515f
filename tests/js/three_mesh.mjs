// Load a glTF file with three.js (GLTFLoader, in plain Node) and describe its meshes as three.js
// sees them, posed by one animation at one time.
//
// Usage: node three_mesh.mjs FILE.glb|.gltf ANIMATION TIME
// Output (stdout): a JSON array, one object per three.js Mesh (one per glTF primitive):
//   {"mesh": glTF mesh index, "primitive": glTF primitive index, "skinned": isSkinnedMesh,
//    "triangles": index count / 3, "vertices": POSITION count,
//    "attributes": {three.js name: {"itemSize", "count", "normalized", "array"}},
//    "morphTargets": number of morph targets,
//    "posed": [[x, y, z] per vertex]: world positions at TIME of animation ANIMATION,
//             three.js's own morphing and skinning (Mesh.getVertexPosition), then matrixWorld}
//
// As in three_pose.mjs: textures become empty placeholders (Node has no image decoder), files
// next to a .gltf are read from disk as data: URLs, ProgressEvent gets a stand-in, and meshopt
// compression is decoded by three's MeshoptDecoder (GLTFLoader.setMeshoptDecoder).
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';
import { AnimationMixer, LoadingManager, LoopOnce, Texture, Vector3 } from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { MeshoptDecoder } from 'three/examples/jsm/libs/meshopt_decoder.module.js';

if (typeof globalThis.ProgressEvent === 'undefined') {
  globalThis.ProgressEvent = class ProgressEvent extends Event {
    constructor(type, { lengthComputable = false, loaded = 0, total = 0 } = {}) {
      super(type);
      Object.assign(this, { lengthComputable, loaded, total });
    }
  };
}

function load(file) {
  const manager = new LoadingManager();
  manager.setURLModifier((url) => {
    if (!url.startsWith('file:')) return url;
    const bytes = fs.readFileSync(fileURLToPath(url));
    return `data:application/octet-stream;base64,${bytes.toString('base64')}`;
  });
  const loader = new GLTFLoader(manager).register((parser) => {
    parser.loadTextureImage = () => Promise.resolve(new Texture());
    return { name: 'NODE_PLACEHOLDER_TEXTURES' };
  });
  loader.setMeshoptDecoder(MeshoptDecoder);
  const data = fs.readFileSync(file);
  const buffer = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
  const resourcePath = `${pathToFileURL(path.dirname(path.resolve(file))).href}/`;
  return new Promise((resolve, reject) => loader.parse(buffer, resourcePath, resolve, reject));
}

function describe(gltf, mesh) {
  const association = gltf.parser.associations.get(mesh) || {};
  const geometry = mesh.geometry;
  const attributes = {};
  for (const [name, attribute] of Object.entries(geometry.attributes)) {
    attributes[name] = {
      itemSize: attribute.itemSize,
      count: attribute.count,
      normalized: attribute.normalized,
      array: attribute.array.constructor.name,
    };
  }
  const position = geometry.attributes.position;
  const vertex = new Vector3();
  const posed = [];
  for (let i = 0; i < position.count; i += 1) {
    mesh.getVertexPosition(i, vertex);
    posed.push(mesh.localToWorld(vertex).toArray());
  }
  return {
    mesh: association.meshes,
    primitive: association.primitives,
    skinned: mesh.isSkinnedMesh === true,
    triangles: geometry.index ? geometry.index.count / 3 : position.count / 3,
    vertices: position.count,
    attributes,
    morphTargets: (geometry.morphAttributes.position || []).length,
    posed,
  };
}

async function main() {
  const [file, animation, time] = process.argv.slice(2);
  const gltf = await load(file);
  const clip = gltf.animations[Number(animation)];
  if (clip) {
    const mixer = new AnimationMixer(gltf.scene);
    const action = mixer.clipAction(clip);
    action.setLoop(LoopOnce, 1);
    action.clampWhenFinished = true;
    action.play();
    mixer.setTime(Number(time));
  }
  gltf.scene.updateMatrixWorld(true);
  const meshes = [];
  gltf.scene.traverse((object) => {
    if (object.isMesh) meshes.push(describe(gltf, object));
  });
  process.stdout.write(JSON.stringify(meshes));
}

main().catch((error) => {
  process.stderr.write(`${error && error.stack ? error.stack : error}\n`);
  process.exit(1);
});
