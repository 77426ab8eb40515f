// Play glTF animations with three.js (GLTFLoader + AnimationMixer) in plain Node and print the
// world position of the requested glTF nodes at the requested times.
//
// Usage: node three_pose.mjs FILE.glb|.gltf REQUEST.json
//   REQUEST.json: {"animation": INDEX, "times": [t0, t1, ...], "nodes": [nodeIndex, ...]}
//                 or a JSON array of such requests (the file is then loaded once for all).
// Output (stdout), one object per request (an array of them for an array of requests):
//   {"positions": [[[x, y, z] per node] per time],
//    "inScene": [whether the node is in gltf.scene, per node],
//    "duration": the clip's duration in three.js (its longest track),
//    "sceneMatrix": gltf.scene.matrixWorld, column-major}
//
// Node has no image decoder (no document, Image, createImageBitmap or `self`), so every texture
// becomes an empty placeholder THREE.Texture before any image is touched: a plugin replaces
// GLTFParser.loadTextureImage, the one function every texture path goes through (core glTF,
// EXT_texture_webp, EXT_texture_avif, KHR_texture_basisu). Geometry, skins and animations load
// exactly as in a browser.
// EXT_ and KHR_meshopt_compression are decoded by three's own MeshoptDecoder (its wasm build
// of meshoptimizer), registered as an application does with GLTFLoader.setMeshoptDecoder.
// Node's fetch cannot read file: URLs, so external resources (a .bin next to a .gltf) are read
// from disk and handed to three's FileLoader as data: URLs by the loading manager's URL
// modifier; data: URIs in the file go to fetch as they are (Node's fetch decodes them).
// FileLoader reports progress with the browser's ProgressEvent, which Node 20 lacks: a minimal
// stand-in is defined when it is missing.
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

function placeholderTextures(parser) {
  parser.loadTextureImage = () => Promise.resolve(new Texture());
  return { name: 'NODE_PLACEHOLDER_TEXTURES' };
}

function localFilesAsDataURLs(url) {
  if (!url.startsWith('file:')) return url;
  const bytes = fs.readFileSync(fileURLToPath(url));
  return `data:application/octet-stream;base64,${bytes.toString('base64')}`;
}

function load(file) {
  const manager = new LoadingManager();
  manager.setURLModifier(localFilesAsDataURLs);
  const loader = new GLTFLoader(manager).register(placeholderTextures);
  loader.setMeshoptDecoder(MeshoptDecoder);
  const data = fs.readFileSync(file);
  const buffer = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
  const resourcePath = `${pathToFileURL(path.dirname(path.resolve(file))).href}/`;
  return new Promise((resolve, reject) => loader.parse(buffer, resourcePath, resolve, reject));
}

// Every object's local transform and morph weights as loaded, to restore between requests.
function snapshot(scene) {
  const saved = [];
  scene.traverse((object) => saved.push({
    object,
    position: object.position.clone(),
    quaternion: object.quaternion.clone(),
    scale: object.scale.clone(),
    influences: object.morphTargetInfluences ? [...object.morphTargetInfluences] : null,
  }));
  return () => {
    for (const { object, position, quaternion, scale, influences } of saved) {
      object.position.copy(position);
      object.quaternion.copy(quaternion);
      object.scale.copy(scale);
      if (influences) object.morphTargetInfluences.splice(0, influences.length, ...influences);
    }
  };
}

function inScene(scene, object) {
  for (let o = object; o; o = o.parent) if (o === scene) return true;
  return false;
}

async function play(gltf, restore, request) {
  restore();
  const objects = await Promise.all(
    request.nodes.map((index) => gltf.parser.getDependency('node', index)));
  const clip = gltf.animations[request.animation];
  const mixer = new AnimationMixer(gltf.scene);
  const action = mixer.clipAction(clip);
  action.setLoop(LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();
  const world = new Vector3();
  const positions = request.times.map((t) => {
    // LoopOnce + clampWhenFinished pauses the action once it reaches the end, and a paused
    // action ignores later setTime calls: restart it before every jump.
    action.reset();
    mixer.setTime(t);
    gltf.scene.updateMatrixWorld(true);
    return objects.map((object) => object.getWorldPosition(world).toArray());
  });
  mixer.stopAllAction();
  mixer.uncacheRoot(gltf.scene);
  return {
    positions,
    inScene: objects.map((object) => inScene(gltf.scene, object)),
    duration: clip.duration,
    sceneMatrix: gltf.scene.matrixWorld.toArray(),
  };
}

async function main() {
  const [file, requestFile] = process.argv.slice(2);
  const request = JSON.parse(fs.readFileSync(requestFile, 'utf8'));
  const gltf = await load(file);
  const restore = snapshot(gltf.scene);
  let output;
  if (Array.isArray(request)) {
    output = [];
    for (const one of request) output.push(await play(gltf, restore, one));
  } else {
    output = await play(gltf, restore, request);
  }
  process.stdout.write(JSON.stringify(output));
}

main().catch((error) => {
  process.stderr.write(`${error && error.stack ? error.stack : error}\n`);
  process.exit(1);
});
