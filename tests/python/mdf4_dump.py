"""Dump an MDF 4 file as asammdf reads it, as JSON on stdout, for
tests/tests/mdf4.rs: the header comment, and per channel group its name,
comment and channels (name, unit, comment, master flag, raw samples as
IEEE-754 bit patterns, and the
value-to-text pairs its conversion gives for the raw values it holds)."""

import json
import struct
import sys

from asammdf import MDF


def main(path):
    mdf = MDF(path)
    out = {
        "version": mdf.version,
        "header_comment": mdf.header.comment,
        "groups": [],
    }
    for gi, group in enumerate(mdf.groups):
        cg = group.channel_group
        g = {"name": cg.acq_name, "comment": cg.comment, "channels": []}
        for ci, ch in enumerate(group.channels):
            raw = mdf.get(group=gi, index=ci, raw=True)
            entry = {
                "name": ch.name,
                "unit": ch.unit,
                "comment": ch.comment,
                "master": ch.channel_type == 2,
                # IEEE-754 bit patterns: exact through JSON whatever the
                # reader's float parsing does.
                "samples": [
                    struct.unpack("<Q", struct.pack("<d", float(x)))[0] for x in raw.samples
                ],
                "texts": None,
            }
            if ch.conversion is not None:
                phys = mdf.get(group=gi, index=ci, raw=False)
                pairs = {}
                for r, p in zip(raw.samples, phys.samples):
                    pairs[repr(float(r))] = p.decode() if isinstance(p, bytes) else str(p)
                entry["texts"] = pairs
            g["channels"].append(entry)
        out["groups"].append(g)
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
