//! The README is the front door and docs/ holds the rest: the README stays under 10 kB, and
//! every relative link or image in the README and in docs/*.md points at a file that exists
//! (and, with a `#fragment`, at a heading of that file, by GitHub's anchor rule).

use pulldown_cmark::{Event, Parser, Tag, TagEnd};
use std::path::{Path, PathBuf};

const README_LIMIT_BYTES: u64 = 10_000;

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn pages() -> Vec<PathBuf> {
    let mut pages = vec![repo().join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(repo().join("docs"))
        .expect("docs/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    docs.sort();
    pages.extend(docs);
    pages
}

/// GitHub's anchor of a heading: lower case, spaces to hyphens, other punctuation dropped.
fn anchor(heading: &str) -> String {
    heading
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            '-' | '_' => Some(c),
            c if c.is_alphanumeric() => Some(c),
            _ => None,
        })
        .flat_map(char::to_lowercase)
        .collect()
}

/// The anchors of a page's headings, and its link and image targets.
fn read(page: &Path) -> (Vec<String>, Vec<String>) {
    let text = std::fs::read_to_string(page).unwrap_or_else(|e| panic!("{}: {e}", page.display()));
    let mut anchors = Vec::new();
    let mut targets = Vec::new();
    let mut heading: Option<String> = None;
    for event in Parser::new(&text) {
        match event {
            Event::Start(Tag::Heading { .. }) => heading = Some(String::new()),
            Event::Text(t) | Event::Code(t) => {
                if let Some(h) = heading.as_mut() {
                    h.push_str(&t);
                }
            }
            Event::End(TagEnd::Heading(_)) => anchors.extend(heading.take().map(|h| anchor(&h))),
            Event::Start(Tag::Link { dest_url, .. })
            | Event::Start(Tag::Image { dest_url, .. }) => targets.push(dest_url.to_string()),
            _ => {}
        }
    }
    (anchors, targets)
}

#[test]
fn anchors_follow_githubs_rule() {
    assert_eq!(anchor("Accurate irradiance"), "accurate-irradiance");
    assert_eq!(
        anchor("Light for scenes that carry none: --sun and --sky"),
        "light-for-scenes-that-carry-none---sun-and---sky"
    );
}

#[test]
fn readme_is_under_ten_kilobytes() {
    let size = std::fs::metadata(repo().join("README.md"))
        .expect("README")
        .len();
    assert!(size < README_LIMIT_BYTES, "README.md is {size} bytes");
}

#[test]
fn every_relative_link_resolves() {
    let mut broken = Vec::new();
    let mut checked = 0;
    for page in pages() {
        let (own_anchors, targets) = read(&page);
        for target in targets {
            if target.contains("://") || target.starts_with("mailto:") {
                continue;
            }
            checked += 1;
            let (file, fragment) = match target.split_once('#') {
                Some((file, fragment)) => (file, Some(fragment)),
                None => (target.as_str(), None),
            };
            let anchors = if file.is_empty() {
                own_anchors.clone()
            } else {
                let path = page.parent().expect("folder").join(file);
                if !path.exists() {
                    broken.push(format!("{}: {target} (no such file)", page.display()));
                    continue;
                }
                if fragment.is_none() || path.extension().is_none_or(|x| x != "md") {
                    continue;
                }
                read(&path).0
            };
            if let Some(fragment) = fragment {
                if !anchors.iter().any(|a| a == fragment) {
                    broken.push(format!("{}: {target} (no such heading)", page.display()));
                }
            }
        }
    }
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
    assert!(checked > 20, "only {checked} links checked");
}

#[test]
fn every_docs_page_is_linked_from_the_readme() {
    let (_, targets) = read(&repo().join("README.md"));
    for page in pages().into_iter().skip(1) {
        let name = format!("docs/{}", page.file_name().expect("name").to_string_lossy());
        assert!(
            targets
                .iter()
                .any(|t| t.split('#').next() == Some(name.as_str())),
            "{name} is not linked from the README"
        );
    }
}
