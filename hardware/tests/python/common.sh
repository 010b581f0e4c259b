# Shared by the interop scripts (sourced, from the repository root).

# ensure_venv WHO VENV REQUIREMENT IMPORTS: creates VENV with pip's REQUIREMENT (`name==version`)
# unless its Python can already `import IMPORTS`; prints the version installed.
ensure_venv() {
  local who=$1 venv=$2 requirement=$3 imports=$4
  local dist=${requirement%%==*}
  if ! "$venv/bin/python" -c "import $imports" 2>/dev/null; then
    echo "$who: creating $venv with $requirement"
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "$requirement"
  fi
  echo "$who: $dist $("$venv/bin/python" -c "import importlib.metadata as m; print(m.version('$dist'))")"
}

# cargo_target_dir: the workspace's target directory.
cargo_target_dir() {
  cargo metadata --format-version 1 --no-deps --locked |
    python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])'
}
