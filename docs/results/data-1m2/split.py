"""One-off: move a grown training set to its own folder and restore the smaller one.

    python docs/results/data-1m2/split.py K

``data/train/smKK`` was grown in place from 600k to 1.2M records (``sca-gym dataset
--size 1200000``: the first 300 chunks are the 600k dataset's, unchanged). The 1 cm
set's networks now train on the 1.2M records (recipe ``train_of``: folder
``train-1m2``) and the 3 cm set's on the 600k ones, so the grown folder is copied to
``data/train-1m2/smKK`` and ``data/train/smKK`` is cut back to its first chunks with
the manifest it had, checked against the content hash the 3 cm set's card records.
"""
import json
import os
import shutil
import sys

from sca_gym.dataset import load_dataset
from sca_gym.dataset.store import chunk_path, write_manifest

k = int(sys.argv[1])
src, dst = f"data/train/sm{k:02d}", f"data/train-1m2/sm{k:02d}"
card = json.load(open(f"models/icub_v2_5/nn-3cm/sm{k:02d}.json"))["dataset"]
manifest = json.load(open(os.path.join(src, "manifest.json")))
if manifest["records"] == card["records"]:
    sys.exit(f"{src} holds {card['records']} records already")
if not os.path.exists(dst):
    shutil.copytree(src, dst)
assert load_dataset(dst).manifest["records"] == manifest["records"]
*earlier, before = manifest.pop("grown_from")  # the last size it grew from
if earlier:  # the chunks it kept from before that carry those sizes' keys
    manifest["grown_from"] = earlier
for i in range(before["chunks"], manifest["chunks"]):
    if os.path.exists(chunk_path(src, i)):
        os.remove(chunk_path(src, i))
manifest["config"]["size"] = before["size"]
manifest.update(config_key=before["config_key"], chunks=before["chunks"],
                records=before["size"], counts=card["counts"], bucket_counts=card["counts"],
                code_version=before["code_version"],
                departure_from_uniform=card["departure_from_uniform"])
write_manifest(src, manifest)
got = load_dataset(src).content_hash
assert got == card["content_hash"], f"{src}: content hash {got} is not the card's"
print(f"{dst}: {load_dataset(dst).manifest['records']} records; {src}: back to "
      f"{before['size']} (content hash matches the 3 cm card)")
