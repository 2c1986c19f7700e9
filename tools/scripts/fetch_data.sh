#!/usr/bin/env bash
# Downloads the Bisk et al. (2016) blocks-world corpus (ybisk/GroundedLanguage, Data/) into DIR
# and verifies it against the checksums of the published commit (753072850d05).
# Usage: tools/scripts/fetch_data.sh [DIR]   (default: data)
#   BLOCKS_DATA_URL=URL  download from another base address instead (a mirror; file:///path works)
# A file is downloaded to FILE.part and renamed when whole, so an interrupted run leaves no partial
# file under the real name; a re-run fetches only what is missing. Exit 3: could not download
# (the message lists what to fetch by hand and where to put it); exit 4: a checksum does not match.
set -euo pipefail
DIR="${1:-data}"
BASE="${BLOCKS_DATA_URL:-https://raw.githubusercontent.com/ybisk/GroundedLanguage/master/Data}"
FILES=(trainset_blank.json.gz devset_blank.json.gz testset_blank.json.gz trainset.json.gz devset.json.gz testset.json.gz)
mkdir -p "$DIR"
cat > "$DIR/SHA256SUMS" <<'SUMS'
10472c20b5e05cacc8c2b53d5126178746784c335baa15b894e469445d816799  devset.json.gz
2c7ba54b5b5e01e371daeadeea084e7f48b75ff7f5ebce6c71505113f7051553  devset_blank.json.gz
631f3ba94092b61c02e45ef55b6590d1b9db32dfa2a6709ce4305e3c59b4a76a  testset.json.gz
85ef6b1453a8c49fc20ffc1cc494da3545aefbf314d9082b995b890a6d555443  testset_blank.json.gz
d6bbdb48f15c39bde26572338c668b80989b0e446a99b7f4539ef3dde3bd1242  trainset.json.gz
c6cb11712306d56e0eb05eae11e7be3aa46bb24532f07e5dc40cf9b79e21f6a9  trainset_blank.json.gz
SUMS
i=0
for f in "${FILES[@]}"; do
  i=$((i + 1))
  if [ -s "$DIR/$f" ]; then
    echo "[$i/${#FILES[@]}] $f: already there"
    continue
  fi
  echo "[$i/${#FILES[@]}] downloading $BASE/$f"
  if ! curl -fsSL --retry 3 --connect-timeout 20 -o "$DIR/$f.part" "$BASE/$f"; then
    rm -f "$DIR/$f.part"
    {
      echo "error: could not download $BASE/$f"
      echo "Without network access, fetch these files by hand from"
      echo "  https://raw.githubusercontent.com/ybisk/GroundedLanguage/master/Data/"
      echo "into $(cd "$DIR" && pwd)/ (or point --data / \$BLOCKS_DATA at a folder that holds them):"
      for g in "${FILES[@]}"; do [ -s "$DIR/$g" ] || echo "  $g"; done
      echo "then re-run tools/scripts/fetch_data.sh $DIR to verify them."
    } >&2
    exit 3
  fi
  mv "$DIR/$f.part" "$DIR/$f"
done
if ! (cd "$DIR" && sha256sum --quiet -c SHA256SUMS); then
  echo "error: a file in $DIR does not match the published checksum (listed above); delete it and re-run" >&2
  exit 4
fi
echo "corpus verified in $DIR"
