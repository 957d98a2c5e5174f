//! Arenas and typed handles for the IR.
//!
//! An [`Arena`] owns values of one kind and hands out [`Handle`]s, small
//! copyable indices that remember what they point to. Each arena keeps a span
//! for every value in a side vector, so the IR types themselves stay free of
//! source positions. A [`UniqueArena`] also deduplicates, so two equal types
//! get one handle and can be compared by handle.

use crate::span::Span;
use indexmap::IndexSet;
use std::fmt;
use std::hash::{Hash, Hasher};
use std::marker::PhantomData;

/// An index into an [`Arena`] or [`UniqueArena`] of `T`.
pub struct Handle<T> {
    index: u32,
    marker: PhantomData<fn() -> T>,
}

impl<T> Handle<T> {
    pub fn index(self) -> usize {
        self.index as usize
    }

    /// Builds a handle from a raw index. Only meaningful for the arena that gave out `index`.
    pub fn from_index(index: usize) -> Handle<T> {
        // Arenas are bounded by the source size limit, far below 2^32 entries;
        // an index past that is a bug, never a handle to some other entry.
        match u32::try_from(index) {
            Ok(index) => Handle { index, marker: PhantomData },
            Err(_) => panic!("arena index {index} does not fit a 32-bit handle"),
        }
    }
}

impl<T> Clone for Handle<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Handle<T> {}
impl<T> PartialEq for Handle<T> {
    fn eq(&self, other: &Self) -> bool {
        self.index == other.index
    }
}
impl<T> Eq for Handle<T> {}
impl<T> PartialOrd for Handle<T> {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl<T> Ord for Handle<T> {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.index.cmp(&other.index)
    }
}
impl<T> Hash for Handle<T> {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.index.hash(state);
    }
}
impl<T> fmt::Debug for Handle<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "#{}", self.index)
    }
}

/// Values of one kind, addressed by [`Handle`], with a span for each.
#[derive(Clone, Debug)]
pub struct Arena<T> {
    items: Vec<T>,
    spans: Vec<Span>,
}

impl<T> Default for Arena<T> {
    fn default() -> Self {
        Arena { items: Vec::new(), spans: Vec::new() }
    }
}

impl<T> Arena<T> {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn append(&mut self, value: T, span: Span) -> Handle<T> {
        self.items.push(value);
        self.spans.push(span);
        Handle::from_index(self.items.len() - 1)
    }

    pub fn span(&self, h: Handle<T>) -> Span {
        self.spans.get(h.index()).copied().unwrap_or_default()
    }

    pub fn get(&self, h: Handle<T>) -> Option<&T> {
        self.items.get(h.index())
    }

    pub fn get_mut(&mut self, h: Handle<T>) -> Option<&mut T> {
        self.items.get_mut(h.index())
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    pub fn iter(&self) -> impl Iterator<Item = (Handle<T>, &T)> {
        self.items.iter().enumerate().map(|(i, v)| (Handle::from_index(i), v))
    }

    pub fn handles(&self) -> impl Iterator<Item = Handle<T>> {
        (0..self.items.len()).map(Handle::from_index)
    }
}

impl<T> std::ops::Index<Handle<T>> for Arena<T> {
    type Output = T;
    fn index(&self, h: Handle<T>) -> &T {
        &self.items[h.index()]
    }
}

impl<T> std::ops::IndexMut<Handle<T>> for Arena<T> {
    fn index_mut(&mut self, h: Handle<T>) -> &mut T {
        &mut self.items[h.index()]
    }
}

/// A deduplicating arena: inserting an equal value returns the existing handle.
#[derive(Clone, Debug)]
pub struct UniqueArena<T: Eq + Hash> {
    set: IndexSet<T>,
}

impl<T: Eq + Hash> Default for UniqueArena<T> {
    fn default() -> Self {
        UniqueArena { set: IndexSet::new() }
    }
}

impl<T: Eq + Hash> UniqueArena<T> {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn insert(&mut self, value: T) -> Handle<T> {
        let (index, _) = self.set.insert_full(value);
        Handle::from_index(index)
    }

    pub fn get(&self, h: Handle<T>) -> Option<&T> {
        self.set.get_index(h.index())
    }

    pub fn len(&self) -> usize {
        self.set.len()
    }

    pub fn is_empty(&self) -> bool {
        self.set.is_empty()
    }

    pub fn iter(&self) -> impl Iterator<Item = (Handle<T>, &T)> {
        self.set.iter().enumerate().map(|(i, v)| (Handle::from_index(i), v))
    }
}

impl<T: Eq + Hash> std::ops::Index<Handle<T>> for UniqueArena<T> {
    type Output = T;
    fn index(&self, h: Handle<T>) -> &T {
        &self.set[h.index()]
    }
}
