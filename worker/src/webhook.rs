//! Webhooks: one signed POST on every terminal state, with the job resource as the body,
//! retried with backoff, each delivery recorded on the job. Sent by whichever process ended the
//! job (the server for a cancelled queued job, a worker otherwise).

use crate::queue::{Job, JobQueue, WebhookDelivery};
use hmac::{Hmac, Mac};
use sha2::Sha256;
use std::net::IpAddr;
use std::sync::Arc;
use std::time::Duration;

#[derive(Debug, Clone)]
pub struct WebhookConfig {
    /// HMAC-SHA256 key for `X-Scanforge-Signature`; unsigned when absent.
    pub secret: Option<String>,
    /// Called for every job, besides the job's own `webhook_url`.
    pub server_url: Option<String>,
    /// Allow private and link-local targets (loopback is always allowed, for local use).
    pub allow_private: bool,
    pub max_attempts: u32,
    pub first_delay: Duration,
    pub timeout: Duration,
}

impl Default for WebhookConfig {
    fn default() -> Self {
        WebhookConfig {
            secret: None,
            server_url: None,
            allow_private: false,
            max_attempts: 5,
            first_delay: Duration::from_millis(500),
            timeout: Duration::from_secs(10),
        }
    }
}

/// `sha256=<hex HMAC-SHA256 of body>`.
pub fn signature(secret: &str, body: &[u8]) -> String {
    // HMAC takes keys of any length, so `new_from_slice` cannot fail.
    let mut mac = <Hmac<Sha256> as Mac>::new_from_slice(secret.as_bytes()).unwrap_or_else(|_| unreachable_key());
    mac.update(body);
    format!("sha256={}", hex::encode(mac.finalize().into_bytes()))
}

#[allow(clippy::panic)]
fn unreachable_key() -> Hmac<Sha256> {
    panic!("HMAC accepts keys of any length")
}

/// Checks a target URL: http(s), and an address that is not private or link-local unless
/// allowed. Resolves the host, so a name pointing at a private address is refused too.
pub async fn check_url(url: &str, allow_private: bool) -> Result<reqwest::Url, String> {
    let parsed = reqwest::Url::parse(url).map_err(|e| format!("webhook_url {url:?} is not a URL: {e}"))?;
    if parsed.scheme() != "http" && parsed.scheme() != "https" {
        return Err(format!("webhook_url must be http or https, not {:?}", parsed.scheme()));
    }
    let host = parsed
        .host_str()
        .ok_or_else(|| format!("webhook_url {url:?} has no host"))?
        .trim_matches(['[', ']'])
        .to_string();
    let port = parsed.port_or_known_default().unwrap_or(80);
    let addrs: Vec<IpAddr> = match host.parse::<IpAddr>() {
        Ok(ip) => vec![ip],
        Err(_) => tokio::net::lookup_host((host.as_str(), port))
            .await
            .map_err(|e| format!("webhook_url host {host:?} does not resolve: {e}"))?
            .map(|a| a.ip())
            .collect(),
    };
    for ip in addrs {
        if !allow_private && is_private(ip) {
            return Err(format!(
                "webhook_url {url:?} points at the private or link-local address {ip}; not allowed on this server"
            ));
        }
    }
    Ok(parsed)
}

fn is_private(ip: IpAddr) -> bool {
    match ip {
        IpAddr::V4(v4) => {
            v4.is_private()
                || v4.is_link_local()
                || v4.is_unspecified()
                || v4.is_broadcast()
                || v4.octets()[0] == 100 && (v4.octets()[1] & 0xc0) == 64
        }
        IpAddr::V6(v6) => v6.is_unique_local() || v6.is_unicast_link_local() || v6.is_unspecified(),
    }
}

/// Sends the webhooks of ended jobs.
pub struct Notifier {
    queue: Arc<dyn JobQueue>,
    config: WebhookConfig,
    client: reqwest::Client,
}

impl Notifier {
    pub fn new(queue: Arc<dyn JobQueue>, config: WebhookConfig) -> Arc<Self> {
        let client = reqwest::Client::builder().timeout(config.timeout).build().unwrap_or_default();
        Arc::new(Notifier { queue, config, client })
    }

    /// Announces `job`'s end in the background (no-op for a job that has not ended).
    pub fn job_ended(self: &Arc<Self>, job: Job) -> Option<tokio::task::JoinHandle<()>> {
        if !job.state.is_terminal() {
            return None;
        }
        let urls: Vec<String> = job.webhook_url.iter().chain(self.config.server_url.iter()).cloned().collect();
        if urls.is_empty() {
            return None;
        }
        let me = self.clone();
        Some(tokio::spawn(async move {
            for url in urls {
                me.deliver(&job, &url).await;
            }
        }))
    }

    async fn deliver(&self, job: &Job, url: &str) {
        let body = match serde_json::to_vec(job) {
            Ok(body) => body,
            Err(e) => return tracing::error!(error = %e, "serialising the webhook body"),
        };
        let mut delay = self.config.first_delay;
        for attempt in 1..=self.config.max_attempts.max(1) {
            let (status, error) = match self.post(url, &body).await {
                Ok(status) if (200..300).contains(&status) => (Some(status), None),
                Ok(status) => (Some(status), Some(format!("the receiver answered HTTP {status}"))),
                Err(e) => (None, Some(e)),
            };
            let delivered = error.is_none();
            let record = WebhookDelivery {
                job_id: job.id.clone(),
                url: url.to_string(),
                event: job.state.as_str().to_string(),
                attempt,
                status,
                error: error.clone(),
                delivered,
                at: String::new(),
            };
            if let Err(e) = self.queue.record_delivery(&record).await {
                tracing::warn!(error = %e, "recording a webhook delivery");
            }
            if delivered {
                return;
            }
            tracing::info!(job = %job.id, url, attempt, error = ?error, "webhook delivery failed");
            tokio::time::sleep(delay).await;
            delay *= 2;
        }
    }

    async fn post(&self, url: &str, body: &[u8]) -> Result<u16, String> {
        let target = check_url(url, self.config.allow_private).await?;
        let mut request = self.client.post(target).header("content-type", "application/json").body(body.to_vec());
        if let Some(secret) = &self.config.secret {
            request = request.header("x-scanforge-signature", signature(secret, body));
        }
        let response = request.send().await.map_err(|e| format!("sending: {e}"))?;
        Ok(response.status().as_u16())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signature_is_the_rfc_4231_hmac() {
        // RFC 4231 test case 2.
        let sig = signature("Jefe", b"what do ya want for nothing?");
        assert_eq!(sig, "sha256=5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843");
    }

    #[tokio::test]
    async fn private_targets_are_refused_unless_allowed() {
        assert!(check_url("http://127.0.0.1:9/hook", false).await.is_ok(), "loopback is for local use");
        for url in [
            "http://10.0.0.5/x",
            "http://192.168.1.1/x",
            "http://169.254.169.254/latest",
            "http://[fe80::1]/x",
            "http://172.16.0.1/",
        ] {
            let err = check_url(url, false).await.expect_err("private");
            assert!(err.contains("private"), "{url}: {err}");
            assert!(check_url(url, true).await.is_ok(), "{url} allowed explicitly");
        }
        assert!(check_url("ftp://127.0.0.1/x", false).await.is_err());
        assert!(check_url("not a url", false).await.is_err());
    }
}
