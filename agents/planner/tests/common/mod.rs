//! What the planner's tests share: a local HTTP endpoint that speaks the OpenAI chat API with
//! scripted answers, and a final utterance as the speech agent publishes it.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::sync::{Arc, Mutex};

use deixis_schemas::{encode, Envelope, SpeechWords, Word};

/// Serves scripted answers: (HTTP status, chat content) per request, in order; records the
/// request bodies.
pub fn server(script: Vec<(u16, String)>) -> (String, Arc<Mutex<Vec<String>>>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/v1", listener.local_addr().unwrap());
    let bodies = Arc::new(Mutex::new(Vec::new()));
    let seen = bodies.clone();
    std::thread::spawn(move || {
        for (status, content) in script {
            let Ok((mut stream, _)) = listener.accept() else {
                return;
            };
            let mut reader = BufReader::new(stream.try_clone().unwrap());
            let mut length = 0;
            loop {
                let mut line = String::new();
                reader.read_line(&mut line).unwrap();
                if line == "\r\n" || line.is_empty() {
                    break;
                }
                if let Some(v) = line.to_lowercase().strip_prefix("content-length:") {
                    length = v.trim().parse().unwrap();
                }
            }
            let mut body = vec![0; length];
            reader.read_exact(&mut body).unwrap();
            seen.lock().unwrap().push(String::from_utf8(body).unwrap());
            let answer = serde_json::json!({"choices": [{"message": {"role": "assistant", "content": content}}]}).to_string();
            let _ = write!(
                stream,
                "HTTP/1.1 {status} X\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{answer}",
                answer.len()
            );
        }
    });
    (url, bodies)
}

pub fn words(text: &str) -> Vec<u8> {
    encode(&SpeechWords {
        envelope: Envelope {
            source: "participant".into(),
            ..Envelope::default()
        },
        utterance: 1,
        words: text
            .split(' ')
            .enumerate()
            .map(|(i, w)| Word {
                text: w.into(),
                start_ns: 1_000_000_000 + i as u64 * 300_000_000,
                end_ns: 1_250_000_000 + i as u64 * 300_000_000,
                confidence: 0.9,
            })
            .collect(),
        text: text.into(),
        is_final: true,
    })
}
