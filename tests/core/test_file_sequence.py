# SPDX-License-Identifier: GPL-3.0-or-later
"""Which files a Blender Volume sequence plays (core.file_sequence.played_paths)."""

import os

from preintegrated_volumes.core.file_sequence import played_paths


def test_a_sequence_plays_its_whole_run_shifted_by_the_offset():
    path = os.path.join("cache", "smoke_0001.vdb")
    played = played_paths(path, True, 4, 2)
    assert played == [path] + [os.path.join("cache", f"smoke_{n:04d}.vdb") for n in (3, 4, 5, 6)]


def test_a_single_file_or_a_name_without_a_number_plays_itself():
    assert played_paths("fog.vdb", True, 10, 0) == ["fog.vdb"]
    assert played_paths("smoke_0007.vdb", False, 10, 0) == ["smoke_0007.vdb"]


def test_numbers_below_zero_are_not_files_and_widths_grow():
    assert played_paths("f_01.vdb", True, 3, -3) == ["f_01.vdb", "f_00.vdb"]
    assert played_paths("f_9.vdb", True, 2, 9)[1:] == ["f_10.vdb", "f_11.vdb"]
