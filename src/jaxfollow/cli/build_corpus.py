#!/usr/bin/env python
"""Convert a folder of BVH files into one compact corpus file at 10 Hz (17 joints).

    jaxfollow build-corpus ../shared/data/bvh src/jaxfollow/assets/corpus/cmu_real.npz
    jaxfollow build-corpus ../shared/data/bvh/bandai1 src/jaxfollow/assets/corpus/bandai1.npz
    jaxfollow build-corpus my_bvh/ corpus.npz --dtype float32

(the first two rebuild the corpora the package carries, ``jaxfollow.data.corpus.CARRIED``,
from the project's data folder). Every ``*.bvh`` / ``*.bvh.gz`` file of IN_DIR
(sorted by name) is loaded with ``jaxfollow.data.load_bvh`` (any rig it maps,
leading T-pose dropped); per clip the file keeps name, subject, action, source
rig, licence and frames.  Labels and licence follow the file names
(``jaxfollow.data.corpus.file_labels``): ``cmu_<subject>_<trial>...`` files
get the CMU subject number and the CMU terms; Bandai-Namco
``dataset-1_<content>_<style>_<id>`` files the subject ``bandai1/<style>``,
the action ``<content>`` and the CC BY-NC 4.0 attribution
(``jaxfollow.data.corpus.BANDAI1_LICENCE``); other files their stem as
subject and the licence ``unknown`` unless --licence names one.  With ``--dtype float16`` the hip-relative joints are
stored in float16; the measured conversion error (metres) is printed and
stored in the file's metadata.  The work is ``jaxfollow.data.corpus.build_corpus``
and ``save_corpus``; read the file back with ``jaxfollow.data.corpus.load_corpus``.

No ``--set KEY=VALUE``: the conversion reads no config file; its only
settings are --dtype and --licence (the 10 Hz rate and the 17-joint skeleton
are the package's fixed format, ``jaxfollow.skeleton``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("in_dir", type=Path, help="folder of BVH files")
    ap.add_argument("out_file", type=Path, help="corpus file to write (.npz)")
    ap.add_argument("--dtype", choices=("float16", "float32"), default="float16",
                    help="storage of the hip-relative joints (the hip path is always float32)")
    ap.add_argument("--licence", default=None,
                    help="licence string for every clip (default: each file's source's terms, "
                         "CMU for cmu_*, CC BY-NC 4.0 for Bandai-Namco dataset-1_*, else 'unknown')")
    args = ap.parse_args(argv)

    from tqdm import tqdm

    from jaxfollow.data.corpus import build_corpus, save_corpus

    if not args.in_dir.is_dir():
        ap.error(f"not a folder: {args.in_dir}")
    files = sorted(p for p in args.in_dir.iterdir() if p.is_file() and p.name.lower().endswith((".bvh", ".bvh.gz")))
    if not files:
        ap.error(f"no .bvh or .bvh.gz files in {args.in_dir}")
    with tqdm(total=len(files), unit="clip") as bar:
        def progress(done, total, name):
            bar.set_postfix_str(name)
            bar.update(1)

        corpus = build_corpus(files, dtype=args.dtype, licence=args.licence, progress=progress)
    path = save_corpus(corpus, args.out_file)
    seconds = sum(c.seconds for c in corpus.clips)
    subjects = sorted({c.subject for c in corpus.clips}, key=lambda s: (len(s), s))
    print(f"{len(corpus.clips)} clips, {seconds:.1f} s at 10 Hz, subjects {', '.join(subjects)}")
    for lic in sorted(set(corpus.licences)):
        print(f"licence ({corpus.licences.count(lic)} clips): {lic}")
    print(f"{args.dtype} conversion error: max {corpus.meta['max_error_m'] * 1000:.3f} mm, "
          f"mean {corpus.meta['mean_error_m'] * 1000:.4f} mm")
    print(f"wrote {path} ({path.stat().st_size / 1024:.1f} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
