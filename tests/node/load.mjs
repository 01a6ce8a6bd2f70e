// Load a .glb with three.js' GLTFLoader (as a standard glTF player would) and evaluate the
// morphed and skinned vertex positions on the CPU at given times of the first clip.
//
// Usage: node load.mjs FILE.glb [--times all|T1,T2,...] [--out RESULT.json] [--bin POSITIONS]
// Prints (or writes) JSON: {targetNames, meshName, clips: [{name, duration, tracks}],
// times, positions: [[x0,y0,z0,x1,...] per time]}. Without a clip, positions holds the bind
// pose once (times = [0]). Images are not decoded (Node has no DOM): a loader plugin stands
// in for each texture with an empty THREE.Texture named after its image, so the materials
// still come out as three.js makes them ("materials" in the result: per mesh of the face,
// its material's name, map, transparency and opacity).
// With --bin, the positions go to that file instead, as raw
// little-endian float32 (times x vertices x 3), and "positions" is null (large meshes).
import { readFile, writeFile } from "node:fs/promises";
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";

function parseArgs(argv) {
  const args = { file: null, times: "all", out: null, bin: null };
  for (let i = 0; i < argv.length; i++) {
    if (argv[i] === "--times") args.times = argv[++i];
    else if (argv[i] === "--out") args.out = argv[++i];
    else if (argv[i] === "--bin") args.bin = argv[++i];
    else args.file = argv[i];
  }
  if (!args.file) {
    console.error("usage: node load.mjs FILE.glb [--times all|T1,T2,...] [--out RESULT.json] [--bin POSITIONS]");
    process.exit(2);
  }
  return args;
}

const args = parseArgs(process.argv.slice(2));
const buf = await readFile(args.file);
const data = buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength);
class StandInTextures {
  constructor(parser) {
    this.parser = parser;
    this.name = "shiwa_stand_in_textures";
  }
  loadTexture(index) {
    const json = this.parser.json;
    const source = json.images[json.textures[index].source];
    const texture = new THREE.Texture();
    texture.name = source.name ?? `image${json.textures[index].source}`;
    texture.userData.mimeType = source.mimeType;
    texture.flipY = false;
    return Promise.resolve(texture);
  }
}
const gltf = await new Promise((resolve, reject) =>
  new GLTFLoader().register((parser) => new StandInTextures(parser)).parse(data, "", resolve, reject),
);

let mesh = null;
const meshes = [];
gltf.scene.traverse((o) => {
  if (o.isMesh) meshes.push(o);
  if (o.isMesh && mesh === null) mesh = o;
});
if (mesh === null) {
  console.error("no mesh in " + args.file);
  process.exit(1);
}
const dict = mesh.morphTargetDictionary ?? {};
const targetNames = Object.keys(dict).sort((a, b) => dict[a] - dict[b]);
const clips = gltf.animations.map((c) => ({
  name: c.name,
  duration: c.duration,
  tracks: c.tracks.map((t) => t.name),
}));

const count = mesh.geometry.getAttribute("position").count;
const v = new THREE.Vector3();
function positionsNow() {
  gltf.scene.updateMatrixWorld(true);
  const out = new Float64Array(count * 3);
  for (let i = 0; i < count; i++) {
    mesh.getVertexPosition(i, v); // morph targets, then the skin (SkinnedMesh)
    out[3 * i] = v.x;
    out[3 * i + 1] = v.y;
    out[3 * i + 2] = v.z;
  }
  return out;
}

let times = [];
const positions = [];
if (gltf.animations.length > 0) {
  const clip = gltf.animations[0];
  if (args.times === "all") {
    const keys = new Set();
    for (const t of clip.tracks) for (const k of t.times) keys.add(k);
    times = [...keys].sort((a, b) => a - b);
  } else {
    times = args.times.split(",").map(Number);
  }
  const mixer = new THREE.AnimationMixer(gltf.scene);
  const action = mixer.clipAction(clip);
  action.setLoop(THREE.LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();
  for (const t of times) {
    mixer.setTime(t);
    positions.push(positionsNow());
  }
} else {
  times = [0];
  positions.push(positionsNow());
}

let positionsOut = positions.map((p) => Array.from(p));
if (args.bin) {
  const all = new Float32Array(positions.length * count * 3);
  positions.forEach((p, k) => all.set(p, k * count * 3));
  await writeFile(args.bin, new Uint8Array(all.buffer));
  positionsOut = null;
}
const materials = meshes.map((m) => ({
  mesh: m.name,
  name: m.material.name,
  map: m.material.map ? m.material.map.name : null,
  transparent: Boolean(m.material.transparent),
  opacity: m.material.opacity,
  vertexColors: Boolean(m.material.vertexColors),
  triangles: (m.geometry.index?.count ?? 0) / 3,
  sharesPositions: m.geometry.getAttribute("position") === mesh.geometry.getAttribute("position"),
  hasUv: m.geometry.getAttribute("uv") !== undefined,
}));
const result = {
  meshName: mesh.name,
  materials,
  isSkinned: Boolean(mesh.isSkinnedMesh),
  targetNames,
  extrasTargetNames: mesh.geometry.userData?.targetNames ?? mesh.userData?.targetNames ?? null,
  clips,
  times,
  positions: positionsOut,
};
const text = JSON.stringify(result);
if (args.out) await writeFile(args.out, text);
else process.stdout.write(text + "\n");
