//! The Prometheus recorder: installed once per process (tests start many servers),
//! rendered by `GET /metrics` together with the pipeline's per-stage figures.

use metrics_exporter_prometheus::{PrometheusBuilder, PrometheusHandle};
use std::sync::OnceLock;

static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();

/// Installs the global recorder on first call and returns its handle. When another
/// recorder was installed first (by an embedding program), the handle renders this
/// server's own figures only.
pub fn install() -> &'static PrometheusHandle {
    HANDLE.get_or_init(|| {
        let builder = PrometheusBuilder::new();
        match builder.install_recorder() {
            Ok(handle) => handle,
            Err(e) => {
                tracing::warn!(error = %e, "a metrics recorder is already installed; /metrics shows the API's own figures only");
                PrometheusBuilder::new().build_recorder().handle()
            }
        }
    })
}

/// Appends one gauge sample in the Prometheus text format.
pub fn push_gauge(out: &mut String, name: &str, labels: &[(&str, &str)], value: f64) {
    out.push_str(name);
    if !labels.is_empty() {
        out.push('{');
        for (i, (k, v)) in labels.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            out.push_str(k);
            out.push_str("=\"");
            for c in v.chars() {
                match c {
                    '\\' => out.push_str("\\\\"),
                    '"' => out.push_str("\\\""),
                    '\n' => out.push_str("\\n"),
                    c => out.push(c),
                }
            }
            out.push('"');
        }
        out.push('}');
    }
    out.push(' ');
    out.push_str(&format!("{value}\n"));
}

/// Appends the `# HELP` and `# TYPE` lines of a gauge family.
pub fn push_help(out: &mut String, name: &str, help: &str) {
    out.push_str(&format!("# HELP {name} {help}\n# TYPE {name} gauge\n"));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauges_escape_label_values() {
        let mut out = String::new();
        push_help(&mut out, "x_total", "things");
        push_gauge(&mut out, "x_total", &[("stage", "a\"b")], 2.5);
        assert_eq!(
            out,
            "# HELP x_total things\n# TYPE x_total gauge\nx_total{stage=\"a\\\"b\"} 2.5\n"
        );
    }
}
