// Runs the Khronos glTF validator (npm gltf-validator) on one .gltf or .glb file, its external
// buffers read from beside it. Prints the report's issues as JSON; exits 0 when there is no
// error, 1 when there are errors, 2 when the file cannot be validated at all.
// Usage: NODE_PATH=$(npm root -g) node gltf_validate.js FILE
'use strict';
const fs = require('fs');
const path = require('path');
const validator = require('gltf-validator');

const file = process.argv[2];
const dir = path.dirname(file);
const readBeside = (uri) =>
  new Promise((resolve, reject) => {
    fs.readFile(path.join(dir, decodeURIComponent(uri)), (error, data) =>
      error ? reject(error.toString()) : resolve(new Uint8Array(data)));
  });

validator
  .validateBytes(new Uint8Array(fs.readFileSync(file)), {
    uri: path.basename(file),
    maxIssues: 0,
    externalResourceFunction: readBeside,
  })
  .then((report) => {
    console.log(JSON.stringify(report.issues));
    process.exit(report.issues.numErrors > 0 ? 1 : 0);
  })
  .catch((error) => {
    console.error(`${file}: ${error}`);
    process.exit(2);
  });
