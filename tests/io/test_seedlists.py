"""Seed 000 list formats: coloured points + LUT, 3D edges, 4D trajectories."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from meshwright.core import FormatError, PointCloud, ValidationError
from meshwright.io import load, save
from meshwright.io.seedlists import (
    edges_as_polylines,
    read_colored_points,
    read_edges,
    read_trajectories,
    write_colored_points,
    write_edges,
    write_trajectories,
)

# The excerpt of seed 000 example 1 (first 22 LUT lines and 24 points of 20253 / 256).
SEED_LUT = """4 3 4
100 115 101
34 60 30
156 170 154
103 59 19
156 116 84
60 25 6
106 87 50
111 142 111
66 86 59
11 31 9
164 143 116
140 97 61
73 59 34
131 115 90
197 171 146
103 89 85
38 33 24
103 61 59
189 145 128
64 40 24
""".splitlines()
SEED_POINTS = """1	49.1197	131.7220	267.5411	184
2	49.1047	130.4994	266.4622	63
3	49.0964	129.4453	264.9246	11
4	49.0844	128.3091	263.5016	11
5	49.0760	127.0986	262.3006	119
6	49.0710	125.8547	261.2533	63
7	49.0579	124.6526	260.0439	119
8	49.0475	123.8343	257.7085	63
9	49.0447	122.7645	255.9879	199
10	49.0368	121.8031	253.9491	199
""".splitlines()

# Seed 000 example 2, verbatim: edge number, then its points "pt# X Y Z".
SEED_EDGES = """208
4	-8.357961	86.432351	16.179710
3	-8.394095	86.807865	18.326264
2	-8.423295	86.445281	18.233076
1	-8.458310	86.073040	18.130099
88
17	4.795672	107.704972	37.667882
16	4.616520	107.161324	37.158550
19	5.022157	106.857872	36.939062
22	5.427253	106.934678	37.538506
23	5.818026	106.676428	37.929777
25	6.202199	106.450813	38.435772
28	6.585283	106.157558	38.651993
32	6.950610	106.021796	39.433740
37	7.338319	105.780109	39.838773
36	7.345116	105.437097	39.674493
42	7.727261	105.176056	39.761104
41	7.736561	104.867786	39.827069
40	7.737465	104.550337	39.883887
44	8.108360	104.603236	40.203418
46	8.479717	104.672375	40.598159
48	8.892128	104.718034	40.767745
52	9.194300	104.527145	41.418401
51	9.189884	104.176308	41.256598
50	9.184122	103.889600	41.427476
55	9.566618	103.636324	41.752906
"""

# Seed 000 example 3, verbatim (first track and the start of the second).
SEED_TRJ = """1	137.501	158.592	19.375	0.001
2	137.448	158.420	19.028	0.002
3	137.361	158.284	19.410	0.001
4	137.321	158.239	19.427	0.001
5	137.164	158.104	20.137	0.001
6	136.892	157.787	20.618	0.002
7	136.625	157.319	20.334	0.002
8	136.483	156.979	19.996	0.001
9	136.404	156.671	19.774	0.001
10	136.380	156.434	19.520	0.002
11	136.386	156.147	19.425	0.002
12	136.395	155.893	19.142	0.002
13	136.428	155.626	18.935	0.002
14	136.519	155.409	18.942	0.003
15	136.674	155.063	18.756	0.003
-1
1	146.015	160.335	24.869	0.000
2	145.981	160.159	24.447	0.001
3	145.906	160.036	24.759	0.001
"""


def _seed_cpts(path: Path) -> Path:
    # pad the excerpt's LUT to the seed's 256 entries with grey levels
    lut = SEED_LUT + [f"{k} {k} {k}" for k in range(len(SEED_LUT), 256)]
    path.write_text("\n".join([str(len(SEED_POINTS)), "256", *lut, *SEED_POINTS]) + "\n")
    return path


# -- coloured points --------------------------------------------------------------------------
def test_seed_coloured_points_zero_and_one_based(tmp_path: Path) -> None:
    path = _seed_cpts(tmp_path / "seed.cpts")
    pc = read_colored_points(path)
    assert len(pc) == 10 and pc.meta["color_base"] == 0 and pc.meta["skipped_lines"] == 0
    np.testing.assert_array_equal(pc.points[0], [49.1197, 131.7220, 267.5411])
    np.testing.assert_array_equal(pc.attributes["point_id"], np.arange(1, 11))
    np.testing.assert_array_equal(pc.attributes["color_index"][:3], [184, 63, 11])
    np.testing.assert_array_equal(pc.colors[2], [164, 143, 116])  # LUT line 11 = colour 11
    np.testing.assert_array_equal(pc.colors[0], [184, 184, 184])
    one = read_colored_points(path, color_base=1)
    np.testing.assert_array_equal(one.colors[2], [11, 31, 9])  # LUT line 10 = colour 11
    assert len(pc.meta["color_table"]) == 256


def test_coloured_points_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    palette = rng.integers(0, 256, (7, 3))
    pc = PointCloud(rng.normal(size=(40, 3)) * 100, palette[rng.integers(0, 7, 40)])
    for base in (0, 1):
        write_colored_points(pc, tmp_path / "c.cpts", color_base=base)
        back = read_colored_points(tmp_path / "c.cpts", color_base=base)
        np.testing.assert_array_equal(back.points, pc.points)
        np.testing.assert_array_equal(back.colors, pc.colors)
        np.testing.assert_array_equal(back.attributes["point_id"], np.arange(1, 41))
        assert len(back.meta["color_table"]) == len(np.unique(pc.colors, axis=0))
    ided = pc.with_attribute("point_id", np.arange(100, 140))
    save(ided, tmp_path / "d.cpts")
    np.testing.assert_array_equal(
        load(tmp_path / "d.cpts").attributes["point_id"], np.arange(100, 140)
    )


def test_coloured_points_tolerance_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "t.cpts"
    path.write_text("4\n2\n0 0 0\n255 255 255\n1 0 0 0 0\n2 0 0 1 1\n3 0 0\n4 0 0 2 2\n")
    pc = read_colored_points(path)
    np.testing.assert_array_equal(pc.attributes["point_id"], [1, 2])
    assert pc.meta["skipped_line_numbers"] == [7, 8]
    assert "colour number 2 is outside the table (0..1); try color_base=1" in pc.meta["warnings"][0]

    cases = [
        ("9\n1\n0 0 0\n1 0 0 0 0\n", "line 1 promises 9 points but the file holds only 1"),
        ("1\n5\n0 0 0\n1 0 0 0 0\n", "line 2 promises 5 colour-table lines"),
        ("1\n2\n0 0 0\n300 0 0\n1 0 0 0 0\n", "line 4: colour-table lines must be 'R G B'"),
        ("one\n2\n", "line 1 must hold the number of points"),
        ("", "ends before the number of points line"),
        ("1\n1\n0 0 0\n1 2 3\n", "no valid point line"),
    ]
    for text, match in cases:
        path.write_text(text)
        with pytest.raises(FormatError, match=match):
            read_colored_points(path)
    path.write_text("1\n1\n0 0 0\n1 0 0 0 0\n7 7 7 7 0\n")
    assert "ignored 1 lines after the 1 points" in read_colored_points(path).meta["warnings"][0]
    with pytest.raises(ValidationError, match="needs `colors`"):
        write_colored_points(PointCloud(np.zeros((1, 3))), tmp_path / "x.cpts")
    with pytest.raises(ValidationError, match="color_base"):
        read_colored_points(path, color_base=2)


# -- edges ------------------------------------------------------------------------------------
def test_seed_edges_with_edge_numbers(tmp_path: Path) -> None:
    path = tmp_path / "seed.edg"
    path.write_text(SEED_EDGES)
    pc = read_edges(path, header="id")
    assert len(pc) == 24 and pc.meta["n_edges"] == 2 and pc.meta["skipped_lines"] == 0
    np.testing.assert_array_equal(pc.attributes["track_id"], [208] * 4 + [88] * 20)
    np.testing.assert_array_equal(pc.attributes["point_id"][:5], [4, 3, 2, 1, 17])
    lines = edges_as_polylines(pc)
    assert [len(p) for p in lines] == [4, 20]
    np.testing.assert_array_equal(lines[0][0], [-8.357961, 86.432351, 16.179710])
    np.testing.assert_array_equal(lines[1][-1], [9.566618, 103.636324, 41.752906])
    # read as counts, "208" promises 208 points: a clear error that suggests header='id'
    with pytest.raises(FormatError, match=r"line 1 promises 208 points for edge 0.*header='id'"):
        read_edges(path)


@pytest.mark.parametrize("header", ["count", "id"])
def test_edges_round_trip(tmp_path: Path, header: str) -> None:
    rng = np.random.default_rng(4)
    track = np.repeat([5, 2, 9], [3, 1, 6]) if header == "id" else np.repeat([0, 1, 2], [3, 1, 6])
    pc = PointCloud(rng.normal(size=(10, 3)), attributes={"track_id": track})
    write_edges(pc, tmp_path / "e.edg", header=header)  # type: ignore[arg-type]
    back = read_edges(tmp_path / "e.edg", header=header)  # type: ignore[arg-type]
    np.testing.assert_array_equal(back.points, pc.points)
    np.testing.assert_array_equal(back.attributes["track_id"], track)
    np.testing.assert_array_equal(back.attributes["point_id"], np.arange(1, 11))
    for a, b in zip(edges_as_polylines(back), edges_as_polylines(pc), strict=True):
        np.testing.assert_array_equal(a, b)


def test_edges_interleaved_tracks_are_grouped(tmp_path: Path) -> None:
    pc = PointCloud(np.arange(12.0).reshape(4, 3), attributes={"track_id": [1, 0, 1, 0]})
    save(pc, tmp_path / "g.edg")
    assert (tmp_path / "g.edg").read_text().splitlines()[0] == "2"
    back = load(tmp_path / "g.edg")
    np.testing.assert_array_equal(back.points, pc.points[[0, 2, 1, 3]])
    np.testing.assert_array_equal(back.attributes["point_id"], [1, 3, 2, 4])


def test_edges_tolerance_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "t.edg"
    path.write_text("3\n1 0 0 0\n2 0 0\n3 1 1 1\n1\n4 2 2 2\n")
    pc = read_edges(path)
    assert len(pc) == 3 and pc.meta["skipped_line_numbers"] == [3]
    np.testing.assert_array_equal(pc.attributes["track_id"], [0, 0, 1])
    path.write_text("2\n1 0 0 0\n2 0 0 0\nx\n")
    with pytest.raises(FormatError, match="line 4 must hold the point count of edge 1"):
        read_edges(path)
    path.write_text("2\n1 0 0 0\n2 0 0 0\n5\n1 0 0 0\n")
    with pytest.raises(FormatError, match=r"line 4 promises 5 points for edge 1.*\(truncated\?\)"):
        read_edges(path)
    path.write_text("1 0 0 0\n7\n2 0 0 0\n")
    pc = read_edges(path, header="id")
    assert pc.meta["skipped_line_numbers"] == [1] and len(pc) == 1
    with pytest.raises(ValidationError, match="`track_id`"):
        write_edges(PointCloud(np.zeros((2, 3))), tmp_path / "x.edg")
    with pytest.raises(ValidationError, match="header"):
        read_edges(path, header="number")  # type: ignore[arg-type]


# -- trajectories -----------------------------------------------------------------------------
def test_seed_trajectories(tmp_path: Path) -> None:
    path = tmp_path / "seed.trj"
    path.write_text(SEED_TRJ)
    pc = read_trajectories(path)
    assert len(pc) == 18 and pc.meta["n_tracks"] == 2 and pc.meta["skipped_lines"] == 0
    np.testing.assert_array_equal(pc.attributes["track_id"], [0] * 15 + [1] * 3)
    np.testing.assert_array_equal(pc.attributes["frame"][:16], [*range(1, 16), 1])
    np.testing.assert_array_equal(
        pc.attributes["value"][[0, 1, 13, 15]], [0.001, 0.002, 0.003, 0.0]
    )
    np.testing.assert_array_equal(pc.points[15], [146.015, 160.335, 24.869])
    assert pc.attributes["frame"].dtype == np.int64 and pc.attributes["value"].dtype == np.float64


def test_trajectories_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    track = np.repeat([0, 1, 2], [4, 2, 5])
    frames = np.concatenate([np.arange(4), [10, 11], np.arange(3, 8)])
    pc = PointCloud(
        rng.normal(size=(11, 3)),
        attributes={"track_id": track, "frame": frames, "value": rng.uniform(0, 1e-3, 11)},
    )
    save(pc, tmp_path / "t.trj")
    assert (tmp_path / "t.trj").read_text().count("-1\n") == 2
    back = load(tmp_path / "t.trj")
    np.testing.assert_array_equal(back.points, pc.points)
    for name in ("track_id", "frame", "value"):
        np.testing.assert_array_equal(back.attributes[name], pc.attributes[name])
    four = pc.replace(attributes={"track_id": track})
    write_trajectories(four, tmp_path / "f.trj")
    back = read_trajectories(tmp_path / "f.trj")
    assert "value" not in back.attributes
    np.testing.assert_array_equal(back.attributes["frame"], [1, 2, 3, 4, 1, 2, 1, 2, 3, 4, 5])


def test_trajectories_tolerance_and_errors(tmp_path: Path) -> None:
    path = tmp_path / "t.trj"
    path.write_text("1 0 0 0 0.1\n2 0 0\n-1\n-1\n1.5 1 1 1 0.2\n3 1 1 1 0.3\n-1\n")
    pc = read_trajectories(path)
    assert pc.meta["skipped_line_numbers"] == [2, 5] and pc.meta["n_tracks"] == 2
    np.testing.assert_array_equal(pc.attributes["track_id"], [0, 1])
    path.write_text("-1\n-1\nhello\n")
    with pytest.raises(FormatError, match="no valid trajectory line"):
        read_trajectories(path)
    with pytest.raises(ValidationError, match="`track_id`"):
        write_trajectories(PointCloud(np.zeros((2, 3))), tmp_path / "x.trj")
