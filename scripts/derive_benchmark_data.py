#!/usr/bin/env python3
"""Derive the benchmark's small data tables from a clone of the public repository
mjhmilla/Millard2023VexatMuscle (its branch elife2023), into xbridge_ros/benchmark/data/.

    git clone -b elife2023 https://github.com/mjhmilla/Millard2023VexatMuscle.git /tmp/vexat
    python scripts/derive_benchmark_data.py /tmp/vexat

Only small derived tables are written (digitized points, downsampled force traces over
the windows the scores use, key points); see docs/benchmark/DATA.md. Each table starts
with '#' lines naming the source repository, commit, file and figure.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = "mjhmilla/Millard2023VexatMuscle"
OUT = Path(__file__).resolve().parents[1] / "xbridge_ros" / "benchmark" / "data"
KBR = "experiments/KirschBoskovRymer1994/data/"
HL = "experiments/HerzogLeonard2002/data/"


def read_dig(path: Path) -> list[np.ndarray]:
    """The curves of an Engauge CSV export: blocks of 'x,CurveN' then x,y rows."""
    curves: list[list[tuple[float, float]]] = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line:
            continue
        if line.startswith("x,"):
            curves.append([])
            continue
        x, y = line.split(",")[:2]
        curves[-1].append((float(x), float(y)))
    return [np.array(c) for c in curves]


def header(commit: str, files: list[str], figure: str, note: str) -> str:
    lines = [f"# source repository: github.com/{REPO} (branch elife2023)",
             f"# commit: {commit}", *[f"# file: {f}" for f in files], f"# figure: {figure}"]
    lines += [f"# {s}" for s in note.splitlines()]
    return "\n".join(lines) + "\n"


def kirsch(src: Path, commit: str) -> None:
    # curve order as the VEXAT scripts label them (main_KirschBoskovRymer1994.m)
    K_sets = [("fig_KirschBoskovRymer1994_Fig9A.csv", "Kirsch 1994 Fig 9A",
               [(0.4, 15), (0.8, 15), (1.6, 15)], "soleus"),
              ("fig_KirschBoskovRymer1994_Fig9B.csv", "Kirsch 1994 Fig 9B",
               [(0.4, 15), (0.4, 35), (0.4, 90), (1.6, 15), (1.6, 35), (1.6, 90)], "soleus"),
              ("fig_KirschBoskovRymer1994_Fig12_K.csv", "Kirsch 1994 Fig 12",
               [(0.8, 35), (0.8, 35)], None)]
    rows = []
    for fname, fig, cells, muscle in K_sets:
        for i, c in enumerate(read_dig(src / KBR / fname)):
            m = muscle or ("soleus" if i == 0 else "medial_gastrocnemius")
            for F, K in c:
                rows.append(f"{fig.split()[-1]},{cells[i][0]},{cells[i][1]},{m},{F:.4f},{K:.4f}")
    text = header(commit, [KBR + f for f, *_ in K_sets], "Kirsch, Boskov & Rymer 1994 Figs 9A, "
                  "9B, 12 (stiffness against mean force)",
                  "digitized points; curve labels as in the VEXAT scripts "
                  "(main_KirschBoskovRymer1994.m)")
    (OUT / "kirsch1994_stiffness.csv").write_text(
        text + "figure,amplitude_mm,bandwidth_hz,muscle,force_N,K_N_per_mm\n"
        + "\n".join(rows) + "\n")
    rows = []
    for i, c in enumerate(read_dig(src / KBR / "fig_KirschBoskovRymer1994_Fig10.csv")):
        for F, B in c:
            rows.append(f"10,,{(15, 35, 90)[i]},soleus,{F:.4f},{B:.6f}")
    for i, c in enumerate(read_dig(src / KBR / "fig_KirschBoskovRymer1994_Fig12_D.csv")):
        m = "soleus" if i == 0 else "medial_gastrocnemius"
        for F, B in c:
            rows.append(f"12,0.8,35,{m},{F:.4f},{B:.6f}")
    text = header(commit, [KBR + "fig_KirschBoskovRymer1994_Fig10.csv",
                           KBR + "fig_KirschBoskovRymer1994_Fig12_D.csv"],
                  "Kirsch, Boskov & Rymer 1994 Figs 10 and 12 (damping against mean force)",
                  "digitized points; Fig 10 gives one curve per bandwidth (amplitude "
                  "not given: empty)")
    (OUT / "kirsch1994_damping.csv").write_text(
        text + "figure,amplitude_mm,bandwidth_hz,muscle,force_N,B_N_s_per_mm\n"
        + "\n".join(rows) + "\n")
    rows = []
    for panel in ("gain", "phase", "coherence"):
        for i, c in enumerate(read_dig(src / KBR / f"fig_KirschBoskovRymer1994_Fig3_{panel}.csv")):
            for f, v in c:
                rows.append(f"{panel},1.6,{(90, 15)[i]},{f:.4f},{v:.5f}")
    text = header(commit, [KBR + f"fig_KirschBoskovRymer1994_Fig3_{p}.csv"
                           for p in ("gain", "phase", "coherence")],
                  "Kirsch, Boskov & Rymer 1994 Fig 3 (1.6 mm, 15 and 90 Hz, mean force 5 N)",
                  "digitized points; gain in N/mm, phase in degrees, coherence squared")
    (OUT / "kirsch1994_fig3.csv").write_text(
        text + "panel,amplitude_mm,bandwidth_hz,frequency_hz,value\n" + "\n".join(rows) + "\n")


# Herzog & Leonard 2002 trials: (figure file, speed mm/s, {trial: force column})
HL_FILES = [
    ("dataHerzogLeonard2002Figure6and7A.csv", 3.0, "Figs 6 and 7A (3 mm/s)",
     {"iso_0mm": "F43 (N)", "iso_9mm": "F44 (N)", "ramp_6_9": "F45 (N)",
      "ramp_3_9": "F47 (N)", "passive_0_9": "F49 (N)", "ramp_0_9": "F50 (N)"}),
    ("dataHerzogLeonard2002Figure7B.csv", 9.0, "Fig 7B (9 mm/s)",
     {"iso_0mm": "F51 (N)", "iso_9mm": "F52 (N)", "ramp_6_9": "F53 (N)",
      "ramp_3_9": "F55 (N)", "ramp_0_9": "F57 (N)", "passive_0_9": "F58 (N)"}),
    ("dataHerzogLeonard2002Figure7C.csv", 27.0, "Fig 7C (27 mm/s)",
     {"iso_0mm": "F59 (N)", "iso_9mm": "F60 (N)", "ramp_6_9": "F61 (N)",
      "ramp_3_9": "F63 (N)", "ramp_0_9": "F65 (N)", "passive_0_9": "F66 (N)"}),
]
HL_TRIALS = ("iso_0mm", "iso_9mm", "ramp_6_9", "ramp_3_9", "ramp_0_9", "passive_0_9")
HL_RATE_HZ = 50  # downsampled from 100 Hz (every second sample)


def herzog_leonard(src: Path, commit: str) -> None:
    key_rows = []
    for fname, speed, fig, cols in HL_FILES:
        path = src / HL / fname
        names = path.read_text().splitlines()[0].split(",")
        d = np.genfromtxt(path, delimiter=",", skip_header=1)[:1500]  # as VEXAT: 15 s
        d = d[~np.isnan(d).any(axis=1)]
        t = d[:, 0]
        step = int(round(1.0 / (HL_RATE_HZ * np.median(np.diff(t)))))
        keep = slice(0, None, step)
        out_cols = ["time_s"]
        arrays = [t[keep]]
        for trial in HL_TRIALS:
            j = names.index(cols[trial])
            out_cols += [f"{trial}_force_N", f"{trial}_length_mm"]
            arrays += [d[keep, j], d[keep, j + 1]]
        table = np.column_stack(arrays)
        text = header(commit, [HL + fname], f"Herzog & Leonard 2002 {fig}",
                      f"force and path-length traces downsampled from 100 Hz to {HL_RATE_HZ} Hz "
                      "(every second sample), first 15 s;\ntrials by the VEXAT scripts' column "
                      "labels: " + ", ".join(f"{k}={v.split()[0]}" for k, v in cols.items()))
        body = "\n".join(",".join(f"{v:.4f}" if i else f"{v:.2f}" for i, v in enumerate(r))
                         for r in table)
        (OUT / f"herzog_leonard2002_{int(speed)}mm_per_s.csv").write_text(
            text + ",".join(out_cols) + "\n" + body + "\n")
        # key points (on the 100 Hz data)
        F = {k: d[:, names.index(cols[k])] for k in HL_TRIALS}
        L = {k: d[:, names.index(cols[k]) + 1] for k in HL_TRIALS}
        iso0 = F["iso_0mm"]
        on = t[np.argmax(iso0 > 0.5 * iso0.max())]
        off = t[len(iso0) - 1 - np.argmax(iso0[::-1] > 0.5 * iso0.max())]
        Lr = L["ramp_0_9"]
        ramp_end = t[np.argmax(Lr > 9.0 - 0.05 * 9.0)]
        ramp_start = ramp_end - 0.95 * 9.0 / speed
        before = (t > off - 0.3) & (t <= off - 0.1)
        after = t > t[-1] - 1.0  # the trial's last second
        f_off = F["ramp_0_9"][before].mean()
        f_iso = F["iso_9mm"][before].mean()
        pfe = F["ramp_0_9"][after].mean() - F["passive_0_9"][after].mean()
        key_rows.append(f"{speed},{on:.2f},{ramp_start:.3f},{ramp_end:.3f},{off:.2f},"
                        f"{F['ramp_0_9'].max():.3f},{f_off:.3f},{f_iso:.3f},{f_off - f_iso:.3f},"
                        f"{pfe:.3f},{F['passive_0_9'][after].mean():.3f}")
    text = header(commit, [HL + f for f, *_ in HL_FILES], "Herzog & Leonard 2002 Figs 6, 7A-C",
                  "key points of the 0->9 mm trials computed by scripts/derive_benchmark_data.py "
                  "from the 100 Hz traces:\nstimulation on/off: the isometric 0 mm force crosses "
                  "half its maximum; ramp end: path length reaches 8.55 mm;\nforce at "
                  "stimulation off: mean over 0.3-0.1 s before; passive: mean over the "
                  "trial's last second; "
                  "RFE = ramp - isometric 9 mm;\nPFE = ramp trial - passive trial after "
                  "deactivation")
    (OUT / "herzog_leonard2002_keypoints.csv").write_text(
        text + "speed_mm_per_s,stim_on_s,ramp_start_s,ramp_end_s,stim_off_s,peak_force_N,"
        "force_at_stim_off_N,isometric_9mm_force_N,rfe_N,pfe_N,passive_after_N\n"
        + "\n".join(key_rows) + "\n")


def leonard2010(src: Path, commit: str) -> None:
    base = "experiments/LeonardJoumaaHerzog2010/data/"
    rows = []
    for part in ("Main", "Inset"):
        path = src / base / f"fig_LeonardJoumaaHerzog2010_Fig2_{part}.csv"
        for i, c in enumerate(read_dig(path)):
            for x, y in c:
                rows.append(f"{part.lower()},{i + 1},{x:.5f},{y:.4f}")
    text = header(commit, [base + f"fig_LeonardJoumaaHerzog2010_Fig2_{p}.csv"
                           for p in ("Main", "Inset")], "Leonard, Joumaa & Herzog 2010 Fig 2",
                  "digitized points as exported (x, y in the figure's axes)")
    (OUT / "leonard2010_fig2.csv").write_text(text + "panel,curve,x,y\n" + "\n".join(rows) + "\n")


def herzog_leonard1997(src: Path, commit: str) -> None:
    base = "experiments/HerzogLeonard1997/"
    forces = read_dig(src / base / "fig_HerzogLeonard1997Fig1A_forces.csv")
    lengths = read_dig(src / base / "fig_HerzogLeonard1997Fig1A_length.csv")
    rows = []
    for i, (Fc, Lc) in enumerate(zip(forces, lengths)):
        # the length curves are 4 corners: start hold, ramp start, ramp end, end hold
        start_mm, end_mm = round(Lc[0, 1]), round(Lc[-1, 1])
        r0, r1 = Lc[1, 0], Lc[2, 0]
        for t, F in Fc:
            rows.append(f"{i + 1},{start_mm},{end_mm},{r0:.4f},{r1:.4f},{t:.4f},{F:.4f}")
    text = header(commit, [base + "fig_HerzogLeonard1997Fig1A_forces.csv",
                           base + "fig_HerzogLeonard1997Fig1A_length.csv"],
                  "Herzog & Leonard 1997 Fig 1A (cat soleus, full activation)",
                  "digitized force points of the 10 isokinetic 4 mm ramps (5 shortening from "
                  "+4 mm, 5 lengthening from -4 mm);\nramp start/end times are the corners "
                  "of the digitized length curves (curve i of each file is trial i)")
    (OUT / "herzog_leonard1997_fig1a.csv").write_text(
        text + "trial,start_mm,end_mm,ramp_start_s,ramp_end_s,time_s,force_N\n"
        + "\n".join(rows) + "\n")


def main() -> int:
    src = Path(sys.argv[1])
    commit = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True,
                            text=True, check=True).stdout.strip()
    OUT.mkdir(parents=True, exist_ok=True)
    kirsch(src, commit)
    herzog_leonard(src, commit)
    herzog_leonard1997(src, commit)
    leonard2010(src, commit)
    for p in sorted(OUT.glob("*.csv")):
        print(f"{p.name}: {p.stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
