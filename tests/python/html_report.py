"""What a reader of rollplant's HTML report finds in it, for the campaign tests (standard library
only: html.parser for the index, xml.etree for the SVG plots).

Usage: html_report.py links INDEX.html  -> JSON list of {"tag", "url"}: every <a href> and
                                           <img src> of the page (in-page "#..." links left out)
       html_report.py limits PLOT.svg   -> JSON {"limits": [{"title", "from_s", "to_s",
                                           "points": [[x, y], ...]}], "rects": [{"x", "y",
                                           "width", "height", "fill"}]}: the limit lines
                                           (<g class="limit">) and the filled rectangles
       html_report.py anchors INDEX.html -> JSON {"ids": [...], "fragments": [...]}: the
                                           page's element ids and its in-page "#..." links
       html_report.py runs PLOT.svg     -> JSON list of {"verdict", "title"}: the runs' points
                                           of a plot over variants (<g class="run pass|fail">)
"""

import json
import sys
import xml.etree.ElementTree as ET
from html.parser import HTMLParser


class Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.links = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        url = attrs.get("href") if tag == "a" else attrs.get("src") if tag == "img" else None
        if url is not None and not url.startswith("#"):
            self.links.append({"tag": tag, "url": url})


class Anchors(HTMLParser):
    def __init__(self):
        super().__init__()
        self.ids, self.fragments = [], []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if "id" in attrs:
            self.ids.append(attrs["id"])
        href = attrs.get("href") if tag == "a" else None
        if href is not None and href.startswith("#"):
            self.fragments.append(href[1:])


def anchors(path):
    parser = Anchors()
    with open(path, encoding="utf-8") as f:
        parser.feed(f.read())
    parser.close()
    return {"ids": parser.ids, "fragments": parser.fragments}


def runs(path):
    root = ET.parse(path).getroot()
    found = []
    for g in root.iter(SVG + "g"):
        classes = g.get("class", "").split()
        if "run" in classes:
            verdict = "fail" if "fail" in classes else "pass"
            found.append({"verdict": verdict, "title": g.findtext(SVG + "title")})
    return found


def links(path):
    parser = Links()
    with open(path, encoding="utf-8") as f:
        parser.feed(f.read())
    parser.close()
    return parser.links


SVG = "{http://www.w3.org/2000/svg}"


def number(value):
    return float(value) if value is not None else None


def limits(path):
    root = ET.parse(path).getroot()
    found = []
    for g in root.iter(SVG + "g"):
        if "limit" not in g.get("class", "").split():
            continue
        line = g.find(SVG + "polyline")
        found.append(
            {
                "title": g.findtext(SVG + "title"),
                "from_s": number(g.get("data-from-s")),
                "to_s": number(g.get("data-to-s")),
                "points": [
                    [float(v) for v in p.split(",")] for p in line.get("points").split()
                ],
            }
        )
    rects = [
        {
            "x": float(r.get("x")),
            "y": float(r.get("y")),
            "width": float(r.get("width")),
            "height": float(r.get("height")),
            "fill": r.get("fill"),
        }
        for r in root.iter(SVG + "rect")
    ]
    return {"limits": found, "rects": rects}


def main():
    mode, path = sys.argv[1], sys.argv[2]
    if mode == "links":
        json.dump(links(path), sys.stdout)
    elif mode == "limits":
        json.dump(limits(path), sys.stdout)
    elif mode == "anchors":
        json.dump(anchors(path), sys.stdout)
    elif mode == "runs":
        json.dump(runs(path), sys.stdout)
    else:
        raise SystemExit(f"unknown mode {mode!r}")


if __name__ == "__main__":
    main()
