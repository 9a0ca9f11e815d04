import sys; sys.path.insert(0, "/work/main/bench")
import numpy as np, pytest, bpy, statistics
import render_helpers as rh
pytestmark = pytest.mark.gpu

def test_cost(addon):
    import bench_media
    from preintegrated_volumes import api
    from preintegrated_volumes.renderer.engine import LastRender
    objs = bench_media.build_scene(64)
    rh.place_camera(bench_media.EYE, lens=bench_media.LENS)
    cases = {"fog": ("fog",), "ball+fog": ("ball", "fog"), "ball": ("ball",)}
    def show(m):
        for n, o in objs.items():
            o.hide_render = n not in m
    t = {c: [] for c in cases}
    for c, m in cases.items():
        show(m); rh.render(384, 384)
    for _ in range(5):
        for c, m in cases.items():
            show(m); rh.render(384, 384); t[c].append(LastRender.frame_ms)
    med = {c: statistics.median(t[c]) for c in cases}
    print("COST", {c: round(v, 1) for c, v in med.items()}, "overlap/sum %.2f" % (med["ball+fog"]/(med["ball"]+med["fog"])))
