//! What the shared SQL needs of a sqlx driver, stated once: binding the values
//! it binds, reading the columns it reads, running statements on a connection
//! or on the pool, and counting the rows a statement changed.
//!
//! sqlx states these per value type (`i64: Encode<Sqlite>`, `&mut
//! SqliteConnection: Executor`). Rust does not carry such where-clauses from a
//! trait to its users, so code generic over `sqlx::Database` would repeat them
//! on every function. Here each is a method of [`SqlDb`], or a bound on one of
//! its associated types (which Rust does carry), implemented for SQLite and
//! PostgreSQL below; generic code needs only `D: SqlDb`.

use sqlx::postgres::{PgConnection, PgQueryResult, PgRow};
use sqlx::query::Query;
use sqlx::sqlite::{SqliteConnection, SqliteQueryResult, SqliteRow};
use sqlx::{
    ColumnIndex, Database, Decode, Encode, Executor, IntoArguments, Pool, Postgres, Sqlite, Type,
};

/// A value both drivers bind (`'t`: what it borrows).
pub(crate) trait Value<'t>:
    Encode<'t, Sqlite> + Type<Sqlite> + Encode<'t, Postgres> + Type<Postgres>
{
}

impl<'t, T> Value<'t> for T where
    T: Encode<'t, Sqlite> + Type<Sqlite> + Encode<'t, Postgres> + Type<Postgres>
{
}

/// A column type both drivers decode.
pub(crate) trait Decoded:
    for<'r> Decode<'r, Sqlite> + Type<Sqlite> + for<'r> Decode<'r, Postgres> + Type<Postgres>
{
}

impl<T> Decoded for T where
    T: for<'r> Decode<'r, Sqlite> + Type<Sqlite> + for<'r> Decode<'r, Postgres> + Type<Postgres>
{
}

/// A column by name or position (`"status"`, `0`) on both drivers' rows.
pub(crate) trait Column: ColumnIndex<SqliteRow> + ColumnIndex<PgRow> {}

impl<I: ColumnIndex<SqliteRow> + ColumnIndex<PgRow>> Column for I {}

/// A row read column by column.
pub(crate) trait Get {
    /// The value of `column` (sqlx's `Row::try_get`).
    fn try_get<T: Decoded, I: Column>(&self, column: I) -> Result<T, sqlx::Error>;
}

/// What a statement did.
pub(crate) trait Affected {
    /// Rows it inserted, updated or deleted.
    fn rows_affected(&self) -> u64;
}

/// A connection that runs statements (`&mut *tx` in a transaction).
pub(crate) trait Conn<D: Database> {
    fn ex(&mut self) -> impl Executor<'_, Database = D>;
}

/// A sqlx driver the shared SQL runs on.
pub(crate) trait SqlDb:
    Database<Connection: Conn<Self>, Row: Get, QueryResult: Affected, Arguments: IntoArguments<Self>>
{
    /// Binds `value` to the next parameter of `query` (sqlx's `Query::bind`).
    fn bind<'q, 't, T: Value<'t>>(
        query: Query<'q, Self, Self::Arguments>,
        value: T,
    ) -> Query<'q, Self, Self::Arguments>;

    /// The pool as an executor: each statement on a pooled connection.
    fn pooled(pool: &Pool<Self>) -> impl Executor<'_, Database = Self>;
}

/// `query.arg(value)`: [`SqlDb::bind`] in a chain, as `Query::bind` would be.
pub(crate) trait Arg: Sized {
    fn arg<'t, T: Value<'t>>(self, value: T) -> Self;
}

impl<D: SqlDb> Arg for Query<'_, D, D::Arguments> {
    fn arg<'t, T: Value<'t>>(self, value: T) -> Self {
        D::bind(self, value)
    }
}

impl SqlDb for Sqlite {
    fn bind<'q, 't, T: Value<'t>>(
        query: Query<'q, Self, Self::Arguments>,
        value: T,
    ) -> Query<'q, Self, Self::Arguments> {
        query.bind(value)
    }

    fn pooled(pool: &Pool<Self>) -> impl Executor<'_, Database = Self> {
        pool
    }
}

impl SqlDb for Postgres {
    fn bind<'q, 't, T: Value<'t>>(
        query: Query<'q, Self, Self::Arguments>,
        value: T,
    ) -> Query<'q, Self, Self::Arguments> {
        query.bind(value)
    }

    fn pooled(pool: &Pool<Self>) -> impl Executor<'_, Database = Self> {
        pool
    }
}

impl Get for SqliteRow {
    fn try_get<T: Decoded, I: Column>(&self, column: I) -> Result<T, sqlx::Error> {
        sqlx::Row::try_get(self, column)
    }
}

impl Get for PgRow {
    fn try_get<T: Decoded, I: Column>(&self, column: I) -> Result<T, sqlx::Error> {
        sqlx::Row::try_get(self, column)
    }
}

impl Affected for SqliteQueryResult {
    fn rows_affected(&self) -> u64 {
        SqliteQueryResult::rows_affected(self)
    }
}

impl Affected for PgQueryResult {
    fn rows_affected(&self) -> u64 {
        PgQueryResult::rows_affected(self)
    }
}

impl Conn<Sqlite> for SqliteConnection {
    fn ex(&mut self) -> impl Executor<'_, Database = Sqlite> {
        self
    }
}

impl Conn<Postgres> for PgConnection {
    fn ex(&mut self) -> impl Executor<'_, Database = Postgres> {
        self
    }
}
