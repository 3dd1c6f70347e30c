#!/usr/bin/env bash
# Rebuild the vendored three.js bundle of the viewer (armplan/io/viewer_assets/three-viewer.min.js).
# Needs node and npm; CI and users never run this (the built file is committed as package data).
#   cd tools/three-bundle && npm ci && bash build.sh
set -euo pipefail
cd "$(dirname "$0")"
out=../../armplan/io/viewer_assets/three-viewer.min.js
version=$(node -p "JSON.parse(require('fs').readFileSync('node_modules/three/package.json')).version")
npx esbuild entry.js --bundle --minify --format=iife --global-name=THREE \
  --legal-comments=none --target=es2020 --outfile=build.js
{
  echo "/*! three.js ${version} (https://threejs.org, npm package 'three'), the parts armplan's viewer"
  echo "    uses (tools/three-bundle/entry.js), bundled by esbuild $(npx esbuild --version)."
  sed 's/^/    /' node_modules/three/LICENSE
  echo "*/"
  cat build.js
} > "$out"
rm build.js
cp node_modules/three/LICENSE ../../armplan/io/viewer_assets/THREE_LICENSE
ls -l "$out"
