#!/usr/bin/env bash
# Downloads the Bisk et al. (2016) blocks-world corpus (ybisk/GroundedLanguage, Data/) into DIR
# and verifies it against the checksums of the published commit.
# Usage: tools/fetch_data.sh [DIR]   (default: data)
set -euo pipefail
DIR="${1:-data}"
BASE="https://raw.githubusercontent.com/ybisk/GroundedLanguage/master/Data"
mkdir -p "$DIR"
cat > "$DIR/SHA256SUMS" <<'SUMS'
10472c20b5e05cacc8c2b53d5126178746784c335baa15b894e469445d816799  devset.json.gz
2c7ba54b5b5e01e371daeadeea084e7f48b75ff7f5ebce6c71505113f7051553  devset_blank.json.gz
631f3ba94092b61c02e45ef55b6590d1b9db32dfa2a6709ce4305e3c59b4a76a  testset.json.gz
85ef6b1453a8c49fc20ffc1cc494da3545aefbf314d9082b995b890a6d555443  testset_blank.json.gz
d6bbdb48f15c39bde26572338c668b80989b0e446a99b7f4539ef3dde3bd1242  trainset.json.gz
c6cb11712306d56e0eb05eae11e7be3aa46bb24532f07e5dc40cf9b79e21f6a9  trainset_blank.json.gz
SUMS
for f in trainset_blank.json.gz devset_blank.json.gz testset_blank.json.gz trainset.json.gz devset.json.gz testset.json.gz; do
  if [ ! -s "$DIR/$f" ]; then
    echo "downloading $f"
    curl -fsSL --retry 3 -o "$DIR/$f.part" "$BASE/$f"
    mv "$DIR/$f.part" "$DIR/$f"
  fi
done
(cd "$DIR" && sha256sum -c SHA256SUMS)
