#!/usr/bin/python3
"""Which particles are the fastest in a frame, and are they spray?

usage: fast_particles.py POINTS.ply KERNEL_RADIUS [SPEED ...]

Reads one `outputs.points` file (the binary PLY sphfx writes; plain
Python, no numpy) and prints, for each speed (default 25 20 15 10 m/s),
how many particles move faster and how many of those have no neighbour
or at most three within the kernel radius (`sphfx check` prints it), then
the 15 fastest with their neighbour counts and positions. A DFSPH step
follows the fastest particle (cfl h / |v|max), so this says what sets the
step of a splash frame. Neighbours are counted by brute force over the
27 cells around each particle.
"""
import math
import struct
import sys

TYPES = {"float": "f", "int": "i", "uchar": "B"}


def read_points(path):
    with open(path, "rb") as f:
        names, fmt, n = [], "<", 0
        while True:
            line = f.readline().decode().strip()
            if line.startswith("element vertex"):
                n = int(line.split()[2])
            elif line.startswith("property"):
                _, kind, name = line.split()
                names.append(name)
                fmt += TYPES[kind]
            elif line == "end_header":
                break
        size = struct.calcsize(fmt)
        data = f.read(n * size)
    if len(data) != n * size:
        sys.exit(f"{path}: truncated ({len(data)} of {n * size} bytes of rows)")
    return names, [struct.unpack_from(fmt, data, i * size) for i in range(n)]


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    names, rows = read_points(sys.argv[1])
    h = float(sys.argv[2])
    speeds = [float(s) for s in sys.argv[3:]] or [25.0, 20.0, 15.0, 10.0]
    col = {name: k for k, name in enumerate(names)}
    pos = [(r[col["x"]], r[col["y"]], r[col["z"]]) for r in rows]
    speed = [math.sqrt(r[col["vx"]] ** 2 + r[col["vy"]] ** 2 + r[col["vz"]] ** 2) for r in rows]
    cells = {}
    key = lambda p: tuple(int(math.floor(c / h)) for c in p)  # noqa: E731
    for i, p in enumerate(pos):
        cells.setdefault(key(p), []).append(i)

    def neighbours(i):
        (x, y, z), (cx, cy, cz) = pos[i], key(pos[i])
        count = 0
        for a in (-1, 0, 1):
            for b in (-1, 0, 1):
                for c in (-1, 0, 1):
                    for j in cells.get((cx + a, cy + b, cz + c), ()):
                        q = pos[j]
                        count += j != i and (q[0] - x) ** 2 + (q[1] - y) ** 2 + (q[2] - z) ** 2 < h * h
        return count

    order = sorted(range(len(pos)), key=lambda i: -speed[i])
    print(f"{sys.argv[1]}: {len(pos)} particles, fastest {speed[order[0]]:.2f} m/s" if pos else "no particles")
    for s in speeds:
        fast = [i for i in order if speed[i] > s]
        counts = [neighbours(i) for i in fast]
        print(f"faster than {s:g} m/s: {len(fast)}, with no neighbour {counts.count(0)}, "
              f"with at most 3 {sum(c <= 3 for c in counts)}")
    for i in order[:15]:
        print(f"  {speed[i]:7.2f} m/s  {neighbours(i):3d} neighbours  at ({pos[i][0]:.3f}, {pos[i][1]:.3f}, {pos[i][2]:.3f})")


if __name__ == "__main__":
    main()
