"""annulus-track: one camera's clip to a per-frame table (CSV): alpha_t, phase and roll for an
overhead camera, the c.g.'s position for a side camera (and its station's speed)."""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

from annulus.cli.common import cap_workers, guarded, make_parser
from annulus.errors import InputError
from annulus.footage.atomic import write_text
from annulus.footage.manifest import model_for_clip
from annulus.footage.safe_io import check_outputs, file_status, input_path, safe_resolve
from annulus.footage.sidecar import camera_for_clip
from annulus.world.registry import camera_profiles


def build_parser() -> argparse.ArgumentParser:
    p = make_parser("annulus-track", __doc__,
                    "annulus-track out/demo/clips/mitchel10 --camera mitchel10 --out m10.csv")
    p.add_argument("clip", help="clip folder (frame_NNNNNN.png/.tif, or one video file, + "
                   "camera.toml) or a video file (its camera.toml beside it)")
    p.add_argument("--camera", choices=sorted(camera_profiles()),
                   help="camera profile; checked against the clip's camera.toml")
    p.add_argument("--model", help="model id (none: from the drop manifest naming the clip)")
    p.add_argument("--out", help="CSV file (none: stdout)")
    p.add_argument("--rerun", metavar="RRD", help="write a rerun recording")
    p.add_argument("--workers", type=int, default=1, help="worker processes")
    return p


@guarded("annulus-track")
def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    if a.workers < 1:
        raise InputError("must be >= 1", field="--workers")
    a.workers = cap_workers(a.workers)
    clip = Path(a.clip)
    if file_status(clip) is None:
        raise InputError("clip not found", clip)
    folder = clip if clip.is_dir() else clip.parent
    # outputs never over inputs: not a frame, the video, the sidecar, a manifest; not each other
    check_outputs({"--out": a.out, "--rerun": a.rerun},
                  [clip, folder / "camera.toml",
                   *(mf for up in safe_resolve(clip).parents[:3] for mf in up.glob("*.toml"))],
                  [folder])
    if a.rerun is not None:
        input_path(a.rerun, "--rerun")  # the recorder takes UTF-8 paths only
    if a.out is None and sys.stdout is None:
        raise InputError("stdout is closed: give --out", field="--out")
    spec = camera_for_clip(folder, a.camera)
    m = model_for_clip(clip, a.model)
    from annulus.pipeline.drop import track_clip
    from annulus.progress import Progress

    # a bar on a terminal only: in logs and pipes stderr keeps to notes and errors (one
    # clip; annulus-drop's progress lines cover the minutes of a whole drop)
    with Progress(None, f"annulus-track: {clip.name}", unit="frame",
                  enabled=sys.stderr.isatty()) as bar:
        res, jpegs = track_clip(clip, spec, m, workers=a.workers, jpeg=bool(a.rerun),
                                progress=bar)
    buf = io.StringIO()
    res.table.to_csv(buf, index=False, float_format="%.6g", lineterminator="\n")
    if a.out:
        write_text(a.out, buf.getvalue())
    else:
        sys.stdout.write(buf.getvalue())
    if a.rerun:
        from annulus.viz.write import write_clip_recording

        write_clip_recording(a.rerun, res, jpegs)
    # notes after the outputs are out: a failed write is then the one line on stderr
    for n in res.notes:
        print(f"annulus-track: note: {n}", file=sys.stderr)
    if spec.kind == "side":
        from annulus.track.side.silhouette import station

        st = station(res.table, spec.profile)
        if st is not None:
            print(f"annulus-track: station at t = {st.t_s:.3f} s: c.g. at z = {st.z_ft:.3f} ft, "
                  f"speed {st.speed_fps:.3f} +- {st.sigma_speed_fps:.3f} ft/s (c.g. placed in "
                  "the drop line's plane, axis vertical: annulus-fuse refines both)",
                  file=sys.stderr)
    counts = res.table.status.value_counts().to_dict()
    st = res.table.status
    if not st.isin(["ok", "partial", "no_light"]).any():
        data = st[~st.isin(["release_segment", "damaged"])]
        why = ("every frame is in the release segment (no data frames)" if data.empty else
               f"the model was not measured in any frame ({len(data)} data frames)")
        print(f"annulus-track: note: {why}", file=sys.stderr)
    print("annulus-track: " + ", ".join(f"{k} {v}" for k, v in counts.items()), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
