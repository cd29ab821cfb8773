"""locostyle.bvh.read on malformed files: every case raises BVHError whose message
names the file and the line, says what was found and what was expected, and no
partial Motion is returned."""
import re

import numpy as np
import pytest

import locostyle
from locostyle import bvh

GOOD = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
1.000000 2.000000 3.000000 4.000000 5.000000 6.000000 7.000000 8.000000 9.000000
1.500000 -2.250000 30.0 0.4 5.0 0.5 7.0 8.0 9.0
"""
LAST = "1.500000 -2.250000 30.0 0.4 5.0 0.5 7.0 8.0 9.0\n"

# (id, old text, new text, line, regular expression the rest of the message matches)
CASES = [
    ("truncated-motion", LAST, "1.500000 -2.250000 30.0", 20,
     r"found end of file after 3 of 9 values of frame 2, expected 9 values"),
    ("missing-frame", LAST, "", 20,
     r"found end of file after 1 frames, expected 2 frames \(Frames: 2\)"),
    ("too-many-values", LAST, LAST[:-1] + " 10\n", 20,
     r"found '10' after 9 values, expected end of line \(frame 2 has too many values\)"),
    ("too-few-values", LAST, "1.5 -2.25 30.0 0.4 5.0 0.5 7.0 8.0\n", 20,
     r"found end of line after 8 values, expected 9 values"),
    ("non-number", LAST, LAST.replace("30.0", "thirty"), 20,
     r"found 'thirty', expected a number \(value 3 of frame 2\)"),
    ("nan", LAST, LAST.replace("30.0", "NaN"), 20, r"found 'NaN', expected a finite number"),
    ("infinity", LAST, LAST.replace("30.0", "inf"), 20, r"found 'inf', expected a finite number"),
    ("float-overflow", LAST, LAST.replace("30.0", "3e40"), 20,
     r"found '3e40', expected a number within float range"),
    ("unknown-channel", "Zrotation Xrotation Yrotation\n    End",
     "Zrotation Xrotation Qrotation\n    End", 9, r"found 'Qrotation', expected a channel name"),
    ("missing-close-brace", "  }\n}\nMOTION", "  }\nMOTION", 15,
     r"found 'MOTION', expected OFFSET, CHANNELS, JOINT, End Site or '}' closing joint 'Hips' "
     r"\(opened at line 2\)"),
    ("extra-close-brace", "}\nMOTION", "}\n}\nMOTION", 16, r"found '}', expected ROOT or MOTION"),
    ("frames-fewer-than-data", "Frames: 2", "Frames: 1", 20,
     r"found '1.500000' after the last of 1 frames, expected end of file \(Frames: 1 on line 17 "
     r"disagrees with the data\)"),
    ("frames-more-than-data", "Frames: 2", "Frames: 9", 17,
     r"found Frames: 9, expected at most \d+: the motion block is truncated or the count is wrong"),
    ("absurd-frames", "Frames: 2", "Frames: 1000000000000", 17,
     r"found Frames: 1000000000000, expected at most \d+"),
    ("negative-frames", "Frames: 2", "Frames: -5", 17, r"found '-5', expected a frame count"),
    ("bad-frame-time", "Frame Time: 0.5", "Frame Time: fast", 18,
     r"found 'fast', expected a positive frame time"),
    ("channel-count", "CHANNELS 3", "CHANNELS 9", 9, r"found '9', expected a channel count 0\.\.6"),
    ("short-offset", "OFFSET 0 10 0", "OFFSET 0 10", 9,
     r"found 'CHANNELS', expected a number \(OFFSET Z of joint 'Chest'\)"),
    ("no-hierarchy", "HIERARCHY", "HIERARCHIE", 1, r"found 'HIERARCHIE', expected HIERARCHY"),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_malformed_file_raises_with_file_and_line(tmp_path, case):
    name, old, new, line, rest = case
    assert old in GOOD
    path = tmp_path / f"{name}.bvh"
    path.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(locostyle.BVHError) as info:
        bvh.read(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}:{line}: "), msg
    assert re.search(rest, msg), msg
    assert isinstance(info.value, ValueError)


def test_good_file_reads(tmp_path):
    """The base of every case above is valid (so each case fails for its own edit)."""
    path = tmp_path / "good.bvh"
    path.write_text(GOOD)
    m = bvh.read(path)
    assert m.n_frames == 2 and m.values[1, 1] == -2.25


def test_crlf_gives_same_values_and_lines(tmp_path):
    path = tmp_path / "crlf.bvh"
    path.write_bytes(GOOD.replace("\n", "\r\n").encode())
    m = bvh.read(path)
    assert np.array_equal(m.values[1], np.array([1.5, -2.25, 30, 0.4, 5, 0.5, 7, 8, 9],
                                                np.float32))
    bad = tmp_path / "crlf_bad.bvh"
    bad.write_bytes(GOOD.replace("30.0", "x").replace("\n", "\r\n").encode())
    with pytest.raises(locostyle.BVHError, match=rf"^{re.escape(str(bad))}:20: found 'x'"):
        bvh.read(bad)


def test_missing_file_is_oserror(tmp_path):
    with pytest.raises(OSError, match="cannot open"):
        bvh.read(tmp_path / "nope.bvh")


def test_binary_garbage(tmp_path):
    path = tmp_path / "garbage.bvh"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(locostyle.BVHError, match=rf"^{re.escape(str(path))}:1: found .*expected HIERARCHY"):
        bvh.read(path)
