// Independent cross-check of protocol/schema with ajv (JSON Schema 2020-12, strict mode).
//
//   node check.mjs SAMPLES_DIR
//
// Compiles every protocol/schema/*.schema.json, then validates each SAMPLES_DIR/<type>_<n>.json
// against <type>'s schema (it must conform) and each SAMPLES_DIR/invalid/<type>_<n>.json (it
// must be refused). Every schema needs at least one conforming sample. protocol_samples writes
// the directory from the C++ builders and examples. Exit status 0 when all agree, 1 otherwise.
import { readFileSync, readdirSync, existsSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import Ajv2020 from "ajv/dist/2020.js";

const here = dirname(fileURLToPath(import.meta.url));
const schemaDir = join(here, "..", "..", "schema");
const samplesDir = process.argv[2];
if (!samplesDir) {
  console.error("usage: node check.mjs SAMPLES_DIR");
  process.exit(2);
}

const ajv = new Ajv2020({ strict: true, allErrors: true });
const validators = new Map();
let failures = 0;
const fail = (text) => {
  console.error(`FAIL ${text}`);
  failures += 1;
};

for (const file of readdirSync(schemaDir).sort()) {
  if (!file.endsWith(".schema.json")) continue;
  const type = file.slice(0, -".schema.json".length);
  try {
    const schema = JSON.parse(readFileSync(join(schemaDir, file), "utf8"));
    if (schema.$schema !== "https://json-schema.org/draft/2020-12/schema") fail(`${file}: $schema is not draft 2020-12`);
    if (schema.properties?.type?.const !== type) fail(`${file}: properties.type.const is not "${type}"`);
    validators.set(type, ajv.compile(schema));
  } catch (e) {
    fail(`${file}: ${e.message}`);
  }
}

const sampleType = (file) => file.replace(/_[0-9]+\.json$/, "");
const readSamples = (dir) =>
  existsSync(dir) ? readdirSync(dir).filter((f) => /^[a-z_]+_[0-9]+\.json$/.test(f)).sort() : [];

const covered = new Set();
let checked = 0;
for (const [dir, mustConform] of [[samplesDir, true], [join(samplesDir, "invalid"), false]]) {
  for (const file of readSamples(dir)) {
    const type = sampleType(file);
    const validate = validators.get(type);
    if (!validate) {
      fail(`${file}: no schema for type "${type}"`);
      continue;
    }
    let message;
    try {
      message = JSON.parse(readFileSync(join(dir, file), "utf8"));
    } catch (e) {
      fail(`${file}: not JSON: ${e.message}`);
      continue;
    }
    const ok = validate(message);
    checked += 1;
    if (mustConform) {
      covered.add(type);
      if (!ok) fail(`${file}: refused: ${ajv.errorsText(validate.errors)}`);
    } else if (ok) {
      fail(`invalid/${file}: conforms, but the C++ validator refuses it`);
    }
  }
}

for (const type of validators.keys()) {
  if (!covered.has(type)) fail(`no conforming sample for "${type}"`);
}

if (failures > 0) {
  console.error(`${failures} failure(s) in ${checked} sample(s) against ${validators.size} schema(s)`);
  process.exit(1);
}
console.log(`ajv agrees: ${validators.size} schemas compile in strict mode, ${checked} samples as expected`);
