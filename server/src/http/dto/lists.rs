//! Pagination (`?page=&page_size=`, the `Paginated` envelope) and raw upload bodies.

use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use crate::http::error::ApiError;
use crate::store;

/// Page selection for list endpoints.
#[derive(Debug, Clone, Copy, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PageQuery {
    /// The page to return, from 1.
    #[param(minimum = 1, default = 1)]
    pub page: Option<u32>,
    /// Items per page, 1 to 500.
    #[param(minimum = 1, maximum = 500, default = 50)]
    pub page_size: Option<u32>,
}

/// The largest page a list returns.
pub const MAX_PAGE_SIZE: u32 = 500;

/// The page size when none is asked for.
pub const DEFAULT_PAGE_SIZE: u32 = 50;

impl PageQuery {
    /// The page and page size, validated (400 when out of range, like any bad query).
    pub fn resolve(&self) -> Result<(u32, u32), ApiError> {
        let page = self.page.unwrap_or(1);
        let size = self.page_size.unwrap_or(DEFAULT_PAGE_SIZE);
        if page == 0 {
            return Err(ApiError::BadRequest("bad query: page starts at 1".into()));
        }
        if size == 0 || size > MAX_PAGE_SIZE {
            return Err(ApiError::BadRequest(format!(
                "bad query: page_size must be 1 to {MAX_PAGE_SIZE}"
            )));
        }
        Ok((page, size))
    }

    /// The SQL window of the page.
    pub fn window(&self) -> Result<store::Window, ApiError> {
        let (page, size) = self.resolve()?;
        Ok(store::Window {
            limit: i64::from(size),
            offset: (i64::from(page) - 1) * i64::from(size),
        })
    }
}

/// One page of a list.
#[derive(Debug, Serialize, ToSchema)]
pub struct Paginated<T: ToSchema> {
    /// The number of items in the whole list.
    pub count: i64,
    /// The URL (path and query) of the next page, or null on the last page.
    pub next: Option<String>,
    /// The URL (path and query) of the previous page, or null on the first page.
    pub previous: Option<String>,
    /// The items of this page.
    pub results: Vec<T>,
}

impl<T: ToSchema> Paginated<T> {
    /// A page of `results` out of `count`, with links built from the request's own URI so
    /// that filters carry over.
    pub fn new(
        results: Vec<T>,
        count: i64,
        q: &PageQuery,
        uri: &axum::http::Uri,
    ) -> Result<Self, ApiError> {
        let (page, size) = q.resolve()?;
        let kept: Vec<&str> = uri
            .query()
            .unwrap_or("")
            .split('&')
            .filter(|kv| {
                !kv.is_empty() && !kv.starts_with("page=") && !kv.starts_with("page_size=")
            })
            .collect();
        let link = |p: u32| {
            let mut q = kept.join("&");
            if !q.is_empty() {
                q.push('&');
            }
            format!("{}?{q}page={p}&page_size={size}", uri.path())
        };
        let shown = i64::from(page) * i64::from(size);
        Ok(Self {
            count,
            next: (shown < count).then(|| link(page + 1)),
            previous: (page > 1).then(|| link(page - 1)),
            results,
        })
    }
}

/// Raw bytes: a file uploaded or downloaded, not JSON.
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
pub struct Binary(pub Vec<u8>);
