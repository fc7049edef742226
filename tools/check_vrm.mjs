// Reads a VRM 1.0 avatar with an independent reader, @pixiv/three-vrm (three.js's VRM loader),
// sets expression weights and prints, as one JSON object on stdout, what three-vrm made of it:
// the meta, the humanoid bones (node names), the expression names and every morphed mesh's
// morph target influences after the expressions were applied. Exit code 1 when the file is
// not read as a VRM 1.0 avatar, 2 for bad usage.
//
//   npm install --prefix "$HOME/.cache/bevy_voca/node" three@0.182.0 @pixiv/three-vrm@3.5.5
//   node tools/check_vrm.mjs AVATAR.vrm '{"aa": 0.8, "happy": 0.5}'
//
// The packages are looked up in $VOCA_GLTF_VALIDATOR (a node_modules folder, shared with the
// glTF validator), else in $HOME/.cache/bevy_voca/node/node_modules. Textures are not decoded
// (Node has no image decoder): a placeholder stands in for each, which changes nothing here.

import { readFile } from 'node:fs/promises';
import { homedir } from 'node:os';
import { join } from 'node:path';
import { pathToFileURL } from 'node:url';

const [file, weightsJson = '{}'] = process.argv.slice(2);
if (!file) {
  console.error("usage: node tools/check_vrm.mjs AVATAR.vrm ['{\"aa\": 0.8}']");
  process.exit(2);
}
const modules = process.env.VOCA_GLTF_VALIDATOR || join(homedir(), '.cache', 'bevy_voca', 'node', 'node_modules');
const load = (p) => import(pathToFileURL(join(modules, p)).href);
let THREE, GLTFLoader, VRMLoaderPlugin;
try {
  THREE = await load('three/build/three.module.js');
  ({ GLTFLoader } = await load('three/examples/jsm/loaders/GLTFLoader.js'));
  ({ VRMLoaderPlugin } = await load('@pixiv/three-vrm/lib/three-vrm.module.js'));
} catch (e) {
  console.error(`three and @pixiv/three-vrm not found in ${modules}: ${e.message}`);
  process.exit(2);
}

const bytes = await readFile(file);
const loader = new GLTFLoader();
loader.register((parser) => ({ name: 'voca_no_images', loadTexture: () => Promise.resolve(new THREE.Texture()) }));
loader.register((parser) => new VRMLoaderPlugin(parser));
const buffer = bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength);
let gltf;
try {
  gltf = await loader.parseAsync(buffer, '');
} catch (e) {
  console.error(`${file}: three.js cannot read it: ${e.message}`);
  process.exit(1);
}
const vrm = gltf.userData.vrm;
if (!vrm || vrm.meta?.metaVersion !== '1') {
  console.error(`${file}: not read as a VRM 1.0 avatar (meta version ${vrm?.meta?.metaVersion})`);
  process.exit(1);
}
const weights = JSON.parse(weightsJson);
for (const [name, w] of Object.entries(weights)) {
  vrm.expressionManager.setValue(name, w);
}
vrm.update(0);

const humanBones = {};
for (const [bone, { node }] of Object.entries(vrm.humanoid.humanBones)) {
  humanBones[bone] = node.name;
}
// three.js makes a mesh of each glTF primitive; those of one glTF mesh must carry the same
// influences (the expressions bind the mesh's targets), reported once with their count
let influences = null;
let primitives = 0;
let consistent = true;
vrm.scene.traverse((o) => {
  if (o.morphTargetInfluences && o.morphTargetInfluences.length) {
    const w = Array.from(o.morphTargetInfluences);
    if (influences === null) influences = w;
    else consistent &&= w.length === influences.length && w.every((x, i) => x === influences[i]);
    primitives += 1;
  }
});
console.log(JSON.stringify({
  metaVersion: vrm.meta.metaVersion,
  name: vrm.meta.name,
  licenseUrl: vrm.meta.licenseUrl,
  humanBones,
  expressions: vrm.expressionManager.expressions.map((e) => e.expressionName),
  lookAtType: vrm.lookAt?.applier?.constructor?.type ?? null,
  lookAtOffset: vrm.lookAt ? vrm.lookAt.offsetFromHeadBone.toArray() : null,
  primitives,
  consistent,
  influences,
}));
