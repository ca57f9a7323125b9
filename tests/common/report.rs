//! What a reader of a campaign's HTML report (`rollplant test --report DIR`) finds in it,
//! through `tests/python/html_report.py`.

use std::path::Path;

/// The report in `dir` links (relatively) every file it has besides `index.html`, and no file
/// that is not there; returns what it links.
pub fn assert_report_links_its_files(dir: &Path) -> std::collections::BTreeSet<String> {
    let links = super::run_json(
        "html_report.py",
        &["links", dir.join("index.html").to_str().unwrap()],
        &serde_json::Value::Null,
    );
    let mut linked = std::collections::BTreeSet::new();
    for l in links.as_array().unwrap() {
        let url = l["url"].as_str().unwrap();
        assert!(
            !url.contains(':') && !url.starts_with('/'),
            "a relative link: {url}"
        );
        assert!(dir.join(url).is_file(), "{url} is linked but not written");
        if l["tag"] == "a" {
            linked.insert(url.to_owned());
        }
    }
    for entry in std::fs::read_dir(dir).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if name != "index.html" {
            assert!(
                linked.contains(&name),
                "{name} is written but not linked: {linked:?}"
            );
        }
    }
    println!("the index links {linked:?}");
    linked
}

/// Every in-page link (`#...`) of the report in `dir` names an element of the page.
pub fn assert_report_anchors_resolve(dir: &Path) {
    let a = super::run_json(
        "html_report.py",
        &["anchors", dir.join("index.html").to_str().unwrap()],
        &serde_json::Value::Null,
    );
    let ids: std::collections::BTreeSet<&str> = a["ids"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for f in a["fragments"].as_array().unwrap() {
        let f = f.as_str().unwrap();
        assert!(ids.contains(f), "#{f} is linked but no element has that id");
    }
}

/// The runs' points of a plot over variants in `svg`: (failed, title) each.
pub fn plotted_runs(svg: &Path) -> Vec<(bool, String)> {
    let r = super::run_json(
        "html_report.py",
        &["runs", svg.to_str().unwrap()],
        &serde_json::Value::Null,
    );
    r.as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["verdict"] == "fail",
                p["title"].as_str().unwrap().to_owned(),
            )
        })
        .collect()
}
