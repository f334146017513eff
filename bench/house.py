#!/usr/bin/env python3
"""The house's measures (issue: a house a newcomer can live in), printed as a table.

    python3 bench/house.py [ROOT]

Per crate: lines of Rust (src, tests, benches, examples); library files over 800 lines; functions
over 150 lines (rustfmt'd code: from a `fn` line to the closing brace at its indentation);
`println!`/`eprintln!` in library code (src/ of crates other than the binaries' main files, test
modules excluded); string literals naming a registry, reports or keys folder joined onto a path
outside gaitcast-layout. The workspace test tests/invariants.rs enforces the same rules.
"""
import os, re, sys

ROOT = sys.argv[1] if len(sys.argv) > 1 else "."
BINARIES = {"gaitcast-cli", "gaitcast-suit-node"}
FN = re.compile(r"^(\s*)(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?fn\s+(\w+)")
PRINT = re.compile(r"\b(e?println!)\s*\(")
NAMES = ("registry|reports|keys|runs|experiments|claims|queue|suit-evals|suits|shared|checkpoints|slurm|tls|"
         r"gaitcast\.duckdb|deployments\.jsonl|executions\.jsonl|run\.json|eval\.json|model|current\.bundle|"
         r"suit\.pub|lab\.key|lab\.pub|ca\.crt|ca\.key|lab\.crt")
JOIN = re.compile(r'(\.join|Path::new|PathBuf::from)\("(' + NAMES + r')["/]')


def rust_files(path):
    for d, _, files in os.walk(path):
        for f in files:
            if f.endswith(".rs"):
                yield os.path.join(d, f)


def library_lines(path):
    """The lines of a file before its first `#[cfg(test)]` (the library part)."""
    out = []
    for line in open(path, encoding="utf-8"):
        if line.strip() == "#[cfg(test)]":
            break
        out.append(line)
    return out


def is_test_file(path):
    base = os.path.basename(path)
    return "/tests/" in path or base.endswith("_tests.rs") or base == "tests.rs" or "/benches/" in path or "/examples/" in path


def long_functions(lines):
    out = []
    for i, line in enumerate(lines):
        m = FN.match(line)
        if not m or line.rstrip().endswith(";"):
            continue
        indent = m.group(1)
        for j in range(i + 1, len(lines)):
            if lines[j].rstrip() == indent + "}":
                if j - i + 1 > 150:
                    out.append((m.group(7), j - i + 1, i + 1))
                break
    return out


def main():
    crates = sorted(os.listdir(os.path.join(ROOT, "crates")))
    totals = dict(lines=0, big=0, fns=0, prints=0, joins=0)
    print(f"{'crate':22} {'lines':>7} {'files>800':>9} {'fns>150':>8} {'prints':>7} {'joins':>6}")
    details = []
    for c in crates:
        base = os.path.join(ROOT, "crates", c)
        if not os.path.isdir(base):
            continue
        lines = big = fns = prints = joins = 0
        for f in rust_files(base):
            text = open(f, encoding="utf-8").read().splitlines(True)
            lines += len(text)
            rel = os.path.relpath(f, ROOT)
            src = "/src/" in f and not is_test_file(f)
            if src and len(text) > 800:
                big += 1
                details.append(f"file {rel}: {len(text)} lines")
            if src:
                lib = library_lines(f)
                for name, n, at in long_functions(lib):
                    fns += 1
                    details.append(f"fn {rel}:{at} {name}: {n} lines")
                is_main = c in BINARIES or f.endswith("/main.rs") or "/bin/" in f
                if not is_main:
                    for k, l in enumerate(lib):
                        if PRINT.search(l) and not l.strip().startswith("//"):
                            prints += 1
                            details.append(f"print {rel}:{k + 1}")
                if c != "gaitcast-layout":
                    for k, l in enumerate(lib):
                        if JOIN.search(l) and not l.strip().startswith("//"):
                            joins += 1
                            details.append(f"join {rel}:{k + 1}: {l.strip()}")
        print(f"{c:22} {lines:7} {big:9} {fns:8} {prints:7} {joins:6}")
        for k, v in zip(("lines", "big", "fns", "prints", "joins"), (lines, big, fns, prints, joins)):
            totals[k] += v
    print(f"{'total':22} {totals['lines']:7} {totals['big']:9} {totals['fns']:8} {totals['prints']:7} {totals['joins']:6}")
    print()
    for d in details:
        print(d)


main()
