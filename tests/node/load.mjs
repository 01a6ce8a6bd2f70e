// Load a .glb with three.js' GLTFLoader (as a standard glTF player would) and evaluate the
// morphed and skinned vertex positions on the CPU at given times of the first clip.
//
// Usage: node load.mjs FILE.glb [--times all|T1,T2,...] [--out RESULT.json] [--bin POSITIONS]
// Prints (or writes) JSON: {targetNames, meshName, clips: [{name, duration, tracks}],
// times, positions: [[x0,y0,z0,x1,...] per time]}. Without a clip, positions holds the bind
// pose once (times = [0]), in the scene's frame (an unskinned mesh's node transform applied). Images are not decoded (Node has no DOM): a loader plugin stands
// in for each texture with an empty THREE.Texture named after its image, so the materials
// still come out as three.js makes them ("materials" in the result: per mesh of the face,
// its material's name, map, transparency and opacity).
// With --bin, the positions go to that file instead, as raw
// little-endian float32 (times x vertices x 3), and "positions" is null (large meshes).
// With --normals FILE, the shading normals three.js' shader computes at the same times go to
// that file the same way: the rest NORMAL plus each morph target's NORMAL delta times its
// influence (morphTargetsRelative, as GLTFLoader sets it), turned by the skin matrix and
// normalised (three.js' morphnormal_vertex and skinnormal_vertex chunks, here on the CPU).
// --rest-normals leaves the morph NORMAL deltas out (a file without them, or a player that
// ignores them). --clip NAME plays that clip instead of the first. EXT_meshopt_compression files are
// decoded with three.js' MeshoptDecoder.
import { readFile, writeFile } from "node:fs/promises";
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
import { MeshoptDecoder } from "three/examples/jsm/libs/meshopt_decoder.module.js";

function parseArgs(argv) {
  const args = { file: null, times: "all", out: null, bin: null, normals: null, clip: null };
  for (let i = 0; i < argv.length; i++) {
    if (argv[i] === "--times") args.times = argv[++i];
    else if (argv[i] === "--out") args.out = argv[++i];
    else if (argv[i] === "--bin") args.bin = argv[++i];
    else if (argv[i] === "--normals") args.normals = argv[++i];
    else if (argv[i] === "--clip") args.clip = argv[++i];
    else if (argv[i] === "--rest-normals") args.restNormals = true;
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
  new GLTFLoader().setMeshoptDecoder(MeshoptDecoder).register((parser) => new StandInTextures(parser)).parse(data, "", resolve, reject),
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
    if (!mesh.isSkinnedMesh) v.applyMatrix4(mesh.matrixWorld); // e.g. a quantised mesh's node scale
    out[3 * i] = v.x;
    out[3 * i + 1] = v.y;
    out[3 * i + 2] = v.z;
  }
  return out;
}

const nrm = new THREE.Vector3();
const tmp = new THREE.Vector3();
const skinM = new THREE.Matrix4();
const boneM = new THREE.Matrix4();
function normalsNow() {
  gltf.scene.updateMatrixWorld(true);
  const geo = mesh.geometry;
  const base = geo.getAttribute("normal");
  const morphs = args.restNormals ? [] : geo.morphAttributes.normal ?? [];
  const infl = mesh.morphTargetInfluences ?? [];
  const relative = geo.morphTargetsRelative;
  let sum = 0;
  for (const w of infl) sum += w;
  const skinned = Boolean(mesh.isSkinnedMesh);
  let si, sw, bones;
  if (skinned) {
    mesh.skeleton.update();
    si = geo.getAttribute("skinIndex");
    sw = geo.getAttribute("skinWeight");
    bones = mesh.skeleton.boneMatrices;
  }
  const out = new Float32Array(count * 3);
  for (let i = 0; i < count; i++) {
    nrm.fromBufferAttribute(base, i).multiplyScalar(relative ? 1 : 1 - sum);
    for (let k = 0; k < morphs.length; k++) {
      const w = infl[k];
      if (w) nrm.addScaledVector(tmp.fromBufferAttribute(morphs[k], i), w);
    }
    if (skinned) {
      const e = skinM.elements;
      e.fill(0);
      for (let s = 0; s < 4; s++) {
        const w = sw.getComponent(i, s);
        if (!w) continue;
        boneM.fromArray(bones, 16 * si.getComponent(i, s));
        for (let c = 0; c < 16; c++) e[c] += w * boneM.elements[c];
      }
      skinM.premultiply(mesh.bindMatrixInverse).multiply(mesh.bindMatrix);
      nrm.transformDirection(skinM); // the upper 3x3, normalised
    }
    nrm.normalize();
    out[3 * i] = nrm.x;
    out[3 * i + 1] = nrm.y;
    out[3 * i + 2] = nrm.z;
  }
  return out;
}

let times = [];
const positions = [];
const normals = [];
if (gltf.animations.length > 0) {
  const clip = args.clip === null ? gltf.animations[0] : gltf.animations.find((c) => c.name === args.clip);
  if (clip === undefined) {
    console.error(`no clip ${args.clip} in ${args.file}`);
    process.exit(1);
  }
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
    if (args.normals) normals.push(normalsNow());
  }
} else {
  times = [0];
  positions.push(positionsNow());
  if (args.normals) normals.push(normalsNow());
}
if (args.normals) {
  const all = new Float32Array(normals.length * count * 3);
  normals.forEach((p, k) => all.set(p, k * count * 3));
  await writeFile(args.normals, new Uint8Array(all.buffer));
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
