//! Which predefined dictionary explains the markers in some images (`detect --dict auto`, and
//! the check behind the warning when the default dictionary finds implausible markers).
//!
//! Every predefined dictionary decodes the same candidates: candidates depend only on the
//! marker size, so they are found once per size (4, 5, 6 and 7 cells) and image, then decoded
//! by each of the 22 dictionaries. A dictionary's tally counts the markers it identifies, those
//! read with no bit corrected apart. The ranking prefers more exact reads (a marker of another
//! dictionary is only ever read with corrections, if at all), then more markers, then the
//! smaller dictionary: OpenCV's 50-, 100-, 250- and 1000-marker dictionaries of one size share
//! their first codes, so when 4x4_50 explains every marker, 4x4_1000 does too, and the smaller
//! one, with its larger error-correction budget and fewer codes to mistake clutter for, is the
//! answer.

use super::candidates::{find_candidates_with, CandidateScratch};
use super::detector::Detector;
use super::dictionary::Dictionary;
use super::error::{DetectError, DictionaryError};
use super::params::DetectorParameters;
use crate::schedule::Execution;
use image::GrayImage;

/// Why a [`DictionarySearch`] cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum DictionarySearchError {
    /// A built-in dictionary cannot be read (a bug in overcam, caught by its tests).
    #[error(transparent)]
    Dictionary(#[from] DictionaryError),
    /// The parameters are invalid for some marker size.
    #[error(transparent)]
    Detect(#[from] DetectError),
}

/// What one dictionary identified in the images given to [`DictionarySearch::add`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DictionaryTally {
    /// overcam's name of the dictionary (`6x6_250`).
    pub name: &'static str,
    /// Markers identified, all images together.
    pub markers: usize,
    /// Of those, read with no bit corrected (Hamming distance 0).
    pub exact: usize,
    /// Images in which it identified at least one marker.
    pub images: usize,
    /// Largest id identified, if any.
    pub max_id: Option<u32>,
}

/// Tallies every predefined dictionary over images, image by image.
#[derive(Debug)]
pub struct DictionarySearch {
    params: DetectorParameters,
    /// One detector per predefined dictionary, in OpenCV's enum order.
    detectors: Vec<Detector>,
    tallies: Vec<DictionaryTally>,
    /// The marker sizes of the dictionaries, each once (candidates are found per size).
    sizes: Vec<usize>,
    scratch: CandidateScratch,
    images: usize,
}

impl DictionarySearch {
    /// A search with detector parameters `params` (as a [`Detector`] takes them).
    ///
    /// # Errors
    /// As [`Detector::new`], for parameters that are invalid for some marker size.
    pub fn new(params: DetectorParameters) -> Result<Self, DictionarySearchError> {
        let mut detectors = Vec::new();
        let mut tallies = Vec::new();
        for name in Dictionary::predefined_names() {
            let dictionary = Dictionary::predefined(name)?;
            detectors.push(Detector::new(dictionary.clone(), params.clone())?);
            tallies.push(DictionaryTally {
                name,
                markers: 0,
                exact: 0,
                images: 0,
                max_id: None,
            });
        }
        let mut sizes: Vec<usize> = detectors
            .iter()
            .map(|d| d.dictionary().marker_size())
            .collect();
        sizes.sort_unstable();
        sizes.dedup();
        Ok(Self {
            params,
            detectors,
            tallies,
            sizes,
            scratch: CandidateScratch::new(),
            images: 0,
        })
    }

    /// Decodes one image with every dictionary and adds to the tallies.
    ///
    /// # Errors
    /// [`DetectError::EmptyImage`] for a 0-pixel image (nothing is added).
    pub fn add(&mut self, gray: &GrayImage) -> Result<(), DetectError> {
        if gray.width() == 0 || gray.height() == 0 {
            return Err(DetectError::EmptyImage {
                width: gray.width(),
                height: gray.height(),
            });
        }
        let execution = Execution::current();
        for &size in &self.sizes {
            let groups =
                find_candidates_with(gray, size, &self.params, &mut self.scratch, &execution);
            for (detector, tally) in self.detectors.iter_mut().zip(&mut self.tallies) {
                if detector.dictionary().marker_size() != size {
                    continue;
                }
                let found = detector.decode_groups_with(gray, &groups, &execution)?;
                tally.markers += found.markers.len();
                tally.exact += found.markers.iter().filter(|m| m.hamming == 0).count();
                tally.images += usize::from(!found.markers.is_empty());
                tally.max_id = tally.max_id.max(found.markers.iter().map(|m| m.id).max());
            }
        }
        self.images += 1;
        Ok(())
    }

    /// Images added so far.
    pub fn images(&self) -> usize {
        self.images
    }

    /// The tally of the dictionary `name` (overcam's name), if it is predefined.
    pub fn tally(&self, name: &str) -> Option<&DictionaryTally> {
        let lower = name.trim().to_ascii_lowercase();
        self.tallies.iter().find(|t| t.name == lower)
    }

    /// Every tally, best explanation first: more exact reads, then more markers, then fewer
    /// codes, then OpenCV's enum order.
    pub fn ranking(&self) -> Vec<DictionaryTally> {
        let mut order: Vec<usize> = (0..self.tallies.len()).collect();
        order.sort_by_key(|&i| {
            let t = &self.tallies[i];
            (
                std::cmp::Reverse(t.exact),
                std::cmp::Reverse(t.markers),
                self.detectors[i].dictionary().len(),
                i,
            )
        });
        order.into_iter().map(|i| self.tallies[i].clone()).collect()
    }

    /// The dictionary that explains the markers best, or `None` when no dictionary identified
    /// any marker.
    pub fn best(&self) -> Option<DictionaryTally> {
        self.ranking().into_iter().next().filter(|t| t.markers > 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aruco::marker_image;

    /// A white image with markers of `dictionary` pasted at 20-pixel margins.
    fn scene(dictionary: &str, ids: &[u32]) -> GrayImage {
        let dict = Dictionary::predefined(dictionary).unwrap();
        let side = 120;
        let mut img = GrayImage::from_pixel(
            40 + (side + 40) * ids.len() as u32,
            side + 80,
            image::Luma([255]),
        );
        for (k, &id) in ids.iter().enumerate() {
            let marker = marker_image(dict, id as usize, side, 1).unwrap();
            image::imageops::overlay(&mut img, &marker, 40 + (side as i64 + 40) * k as i64, 40);
        }
        img
    }

    #[test]
    fn the_smallest_dictionary_holding_every_id_explains_the_markers() {
        let mut search = DictionarySearch::new(DetectorParameters::default()).unwrap();
        search.add(&scene("6x6_250", &[3, 120, 7])).unwrap();
        let best = search.best().expect("some dictionary explains the markers");
        assert_eq!(best.name, "6x6_250", "{:?}", search.ranking());
        assert_eq!((best.markers, best.exact, best.max_id), (3, 3, Some(120)));
        // 6x6_50 and 6x6_100 see only id 3 and 7 of the three.
        assert_eq!(search.tally("6x6_50").unwrap().markers, 2);
        // 6x6_1000 explains them too, but is larger.
        assert_eq!(search.tally("6x6_1000").unwrap().exact, 3);
    }

    #[test]
    fn apriltags_are_told_from_aruco_markers_of_the_same_size() {
        let mut search = DictionarySearch::new(DetectorParameters::default()).unwrap();
        search.add(&scene("apriltag_36h11", &[0, 5, 200])).unwrap();
        search.add(&scene("apriltag_36h11", &[17])).unwrap();
        let best = search.best().unwrap();
        assert_eq!(best.name, "apriltag_36h11", "{:?}", search.ranking());
        assert_eq!((best.exact, best.images), (4, 2));
        assert_eq!(search.images(), 2);
    }

    #[test]
    fn no_markers_no_answer() {
        let mut search = DictionarySearch::new(DetectorParameters::default()).unwrap();
        search
            .add(&GrayImage::from_pixel(200, 150, image::Luma([128])))
            .unwrap();
        assert_eq!(search.best(), None);
        assert!(search
            .add(&GrayImage::new(0, 10))
            .is_err_and(|e| matches!(e, DetectError::EmptyImage { .. })));
        assert_eq!(search.images(), 1);
    }
}
