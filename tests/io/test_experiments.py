"""Shipped experimental data and the validated reader for users' CSV files."""

from __future__ import annotations

import pytest

from spinefem.errors import InputError
from spinefem.io.experiments import load_rom_csv, pressure_targets, shipped_rom


def test_shipped_intact_data_expands_sides():
    points = shipped_rom("intact")
    by_dir = {p.direction: p for p in points}
    assert by_dir["flexion"].rotation_deg == 8.9
    assert by_dir["extension"].rotation_deg == 5.8
    left, right = by_dir["lateral_bending_left"], by_dir["lateral_bending_right"]
    assert left.rotation_deg == right.rotation_deg == 5.7
    assert by_dir["axial_rotation_right"].neutral_zone_deg == 0.4
    assert "Yamamoto" in points[0].source


def test_shipped_disc_curves_and_pressures():
    flex = [p for p in shipped_rom("disc") if p.direction == "flexion"]
    assert [p.moment_Nm for p in flex] == [1.0, 2.5, 5.0, 7.5, 10.0]
    assert shipped_rom("ALL") == []
    targets = pressure_targets()
    assert targets["compression_2000N_nucleus_pressure"].value_MPa == 1.74
    assert targets["compression_2000N_nucleus_pressure"].sd_MPa == 0.52
    assert targets["unloaded_lying_prone"].sd_MPa is None


def test_user_csv_with_stage_column(tmp_path):
    path = tmp_path / "mine.csv"
    path.write_text("# my lab\nlevel,direction,stage,moment_Nm,rotation_deg\n"
                    "L4-L5,flexion,ALL,7.5,6.0\nL4-L5,axial_rotation,ALL,7.5,1.5\n")
    points = load_rom_csv(path)
    assert len(points) == 3 and {p.stage for p in points} == {"ALL"}
    assert points[0].source == "my lab"


@pytest.mark.parametrize(
    ("body", "fragment"),
    [
        ("level,direction,moment_Nm\nL4-L5,flexion,1\n", "missing column"),
        ("level,direction,moment_Nm,rotation_deg\nL3-L4,flexion,1,2\n", ":2: level"),
        ("level,direction,moment_Nm,rotation_deg\nL4-L5,twist,1,2\n", ":2: direction"),
        ("level,direction,moment_Nm,rotation_deg\nL4-L5,flexion,-1,2\n", "moment_Nm"),
        ("level,direction,moment_Nm,rotation_deg\nL4-L5,flexion,1,abc\n", "rotation_deg"),
        ("level,direction,moment_Nm,rotation_deg\nL4-L5,flexion,1\n", "3 values for 4"),
        ("# only a comment\n", "no header"),
    ],
)
def test_bad_csv_names_the_line(tmp_path, body, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(InputError) as info:
        load_rom_csv(path, stage="intact")
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)
