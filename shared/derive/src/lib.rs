//! `#[derive(Fields)]`: the field table of a Lashless wire type, derived from the struct
//! itself so that the names, units, kinds and byte layout that `echo`, `record`, the
//! MCAP and Foxglove schemas, the CSV columns and `docs/wire-layout.md` use are written
//! once, beside the field they describe.
//!
//! Field attributes (`#[field(...)]`, several may be combined with commas):
//!
//! - `unit = "rad"` — the field's unit (shown in schemas and the layout page);
//! - `skip` — padding: in the layout, never shown;
//! - `flags` — a `u32` of `FLAG_*` bits;
//! - `text` — a zero-padded UTF-8 byte field;
//! - `code = Type` — a wire code decoded by `Type: WireCode` (`mode=accelerate`);
//! - `each("a", "b")` — an array shown as one column per element, `<field>_a`, `<field>_b`;
//! - `with = path` — shown as the `&[f64]` that `path(&self)` returns (the planned part
//!   of a fixed array).
//!
//! On the struct, `#[field(layout_only)]` gives a layout and no columns.
//!
//! The doc comment of each field is its description. The generated code names the core
//! crate as `::lashless` (the core declares `extern crate self as lashless`).

use proc_macro::TokenStream;
use proc_macro2::TokenStream as Tokens;
use quote::quote;
use syn::punctuated::Punctuated;
use syn::{
    Data, DeriveInput, Expr, Fields as SynFields, LitStr, Meta, Token, Type, parse_macro_input,
};

/// Derives `lashless::wire::fields::Fields` (see the crate docs for the attributes).
#[proc_macro_derive(Fields, attributes(field))]
pub fn derive_fields(input: TokenStream) -> TokenStream {
    let input = parse_macro_input!(input as DeriveInput);
    match expand(&input) {
        Ok(t) => t.into(),
        Err(e) => e.to_compile_error().into(),
    }
}

/// What the attributes of one field say.
#[derive(Default)]
struct Attrs {
    unit: Option<LitStr>,
    skip: bool,
    flags: bool,
    text: bool,
    code: Option<syn::Path>,
    each: Vec<LitStr>,
    with: Option<syn::Path>,
}

fn attrs(field: &syn::Field) -> syn::Result<Attrs> {
    let mut out = Attrs::default();
    for attr in field.attrs.iter().filter(|a| a.path().is_ident("field")) {
        let metas = attr.parse_args_with(Punctuated::<Meta, Token![,]>::parse_terminated)?;
        for meta in metas {
            match &meta {
                Meta::Path(p) if p.is_ident("skip") => out.skip = true,
                Meta::Path(p) if p.is_ident("flags") => out.flags = true,
                Meta::Path(p) if p.is_ident("text") => out.text = true,
                Meta::NameValue(nv) if nv.path.is_ident("unit") => {
                    out.unit = Some(lit_str(&nv.value)?);
                }
                Meta::NameValue(nv) if nv.path.is_ident("code") => {
                    out.code = Some(path(&nv.value)?)
                }
                Meta::NameValue(nv) if nv.path.is_ident("with") => {
                    out.with = Some(path(&nv.value)?)
                }
                Meta::List(l) if l.path.is_ident("each") => {
                    out.each = l
                        .parse_args_with(Punctuated::<LitStr, Token![,]>::parse_terminated)?
                        .into_iter()
                        .collect();
                }
                _ => return Err(syn::Error::new_spanned(meta, "unknown #[field] attribute")),
            }
        }
    }
    Ok(out)
}

fn lit_str(e: &Expr) -> syn::Result<LitStr> {
    match e {
        Expr::Lit(syn::ExprLit { lit: syn::Lit::Str(s), .. }) => Ok(s.clone()),
        _ => Err(syn::Error::new_spanned(e, "expected a string")),
    }
}

fn path(e: &Expr) -> syn::Result<syn::Path> {
    match e {
        Expr::Path(p) => Ok(p.path.clone()),
        _ => Err(syn::Error::new_spanned(e, "expected a path")),
    }
}

/// The field's doc comment as one line.
fn doc(field: &syn::Field) -> String {
    let lines: Vec<String> = field
        .attrs
        .iter()
        .filter(|a| a.path().is_ident("doc"))
        .filter_map(|a| match &a.meta {
            Meta::NameValue(nv) => lit_str(&nv.value).ok().map(|s| s.value().trim().to_string()),
            _ => None,
        })
        .collect();
    lines.join(" ")
}

/// The value expression and column kind of `expr`, of type `ty`.
fn value(expr: &Tokens, ty: &Type, a: &Attrs) -> syn::Result<(Tokens, Tokens)> {
    let f = quote!(::lashless::wire::fields);
    Ok(if a.flags {
        (quote!(#f::Value::Flags(::core::primitive::u32::from(#expr))), quote!(#f::Kind::Flags))
    } else if a.text {
        (
            quote!(#f::Value::S(::lashless::wire::decode_name(&#expr).to_string())),
            quote!(#f::Kind::Text),
        )
    } else if let Some(code) = &a.code {
        (
            quote!(#f::code_value::<#code>(::core::primitive::u64::from(#expr))),
            quote!(#f::Kind::Code),
        )
    } else if let Type::Array(_) = ty {
        (
            quote!(#f::Value::List(#expr.iter().map(|x| ::core::primitive::f64::from(*x)).collect())),
            quote!(#f::Kind::FloatList),
        )
    } else {
        let float = matches!(ty, Type::Path(p) if p.path.is_ident("f64"));
        let kind = if float { quote!(#f::Kind::Float) } else { quote!(#f::Kind::Int) };
        (quote!(#f::Value::from(#expr)), kind)
    })
}

fn expand(input: &DeriveInput) -> syn::Result<Tokens> {
    let name = &input.ident;
    let Data::Struct(data) = &input.data else {
        return Err(syn::Error::new_spanned(input, "Fields is derived for structs only"));
    };
    let SynFields::Named(named) = &data.fields else {
        return Err(syn::Error::new_spanned(input, "Fields needs named fields"));
    };
    let f = quote!(::lashless::wire::fields);
    // `#[field(layout_only)]` on the struct: a type with a layout but no columns (the
    // command channel's request and reply, which no monitor prints field by field).
    let layout_only = input
        .attrs
        .iter()
        .filter(|a| a.path().is_ident("field"))
        .any(|a| a.parse_args::<syn::Path>().is_ok_and(|p| p.is_ident("layout_only")));
    let mut layout = Vec::new();
    let mut columns = Vec::new();
    let mut values = Vec::new();
    for field in &named.named {
        let Some(ident) = &field.ident else { continue };
        let ty = &field.ty;
        let a = attrs(field)?;
        let doc = doc(field);
        let unit = a.unit.as_ref().map_or_else(String::new, LitStr::value);
        let field_name = ident.to_string();
        layout.push(quote! {
            #f::FieldLayout {
                name: #field_name,
                offset: ::core::mem::offset_of!(#name, #ident),
                size: ::core::mem::size_of::<#ty>(),
                ty: <#ty as #f::WireType>::type_text(),
                unit: #unit,
                doc: #doc,
            }
        });
        if a.skip || layout_only {
            continue;
        }
        let mut push = |column: String, expr: Tokens, ty: &Type| -> syn::Result<()> {
            let (v, kind) = value(&expr, ty, &a)?;
            columns.push(quote! {
                #f::Column { name: #column, unit: #unit, doc: #doc, kind: #kind }
            });
            values.push(v);
            Ok(())
        };
        if let Some(with) = &a.with {
            let column = field_name.clone();
            columns.push(quote! {
                #f::Column { name: #column, unit: #unit, doc: #doc, kind: #f::Kind::FloatList }
            });
            values.push(quote!(#f::Value::List(#with(self).to_vec())));
        } else if a.each.is_empty() {
            push(field_name.clone(), quote!(self.#ident), ty)?;
        } else {
            let Type::Array(array) = ty else {
                return Err(syn::Error::new_spanned(ty, "each(...) needs an array field"));
            };
            for (i, suffix) in a.each.iter().enumerate() {
                let column = format!("{field_name}_{}", suffix.value());
                push(column, quote!(self.#ident[#i]), &array.elem)?;
            }
        }
    }
    let count = columns.len();
    Ok(quote! {
        impl #f::Fields for #name {
            const COUNT: usize = #count;

            fn layout() -> ::std::vec::Vec<#f::FieldLayout> {
                ::std::vec![#(#layout),*]
            }

            fn columns() -> &'static [#f::Column] {
                const COLUMNS: &[#f::Column] = &[#(#columns),*];
                COLUMNS
            }

            fn values(&self) -> ::std::vec::Vec<#f::Value> {
                ::std::vec![#(#values),*]
            }
        }
    })
}
